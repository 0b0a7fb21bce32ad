"""Stage semantic: the labelled LiDAR map, fruit clusters, canopy metrics and occupancy grid (paper 004)."""

from stages.semantic.config import SemanticConfig
from stages.semantic.stage import semantic

__all__ = ["SemanticConfig", "semantic"]
