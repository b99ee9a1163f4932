"""ISO 2631-1:1997 whole-body vibration evaluation -- the public API in one module.

Weightings live in :mod:`vivride_ros.comfort.weighting`, evaluation quantities in
:mod:`vivride_ros.comfort.metrics`; this module re-exports both so callers can write
``from vivride_ros.comfort.iso2631 import ovtv``.
"""

from . import metrics as _metrics
from . import weighting as _weighting
from .metrics import *  # noqa: F403
from .weighting import *  # noqa: F403

__all__ = [*_weighting.__all__, *_metrics.__all__]
