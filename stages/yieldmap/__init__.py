"""Stage yield: refined apple landmarks -> radius, volume and mass with intervals; grid, row and tree totals.

The package is named ``yieldmap`` because ``yield`` is a Python keyword; the
stage and its run-config section are called ``yield``.
"""

from stages.yieldmap.config import YieldConfig
from stages.yieldmap.stage import yield_map

__all__ = ["YieldConfig", "yield_map"]
