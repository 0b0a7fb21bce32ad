"""Helpers shared by several stages: poses, projection, triangulation, interpolation, segment reductions."""
