"""Retina layouts: where the photoreceptors sit and which class each one is.

>>> import biolab
>>> layout = biolab.make_layout("noisy_log_polar", seed=0, eye="left")
>>> layout.n
3600
"""

from .layout import CLASSES, RetinaLayout
from .registry import available_layouts, layouts, make_layout, register_layout
from . import builtin as _builtin  # noqa: F401  (registers the built-in layouts)
from .photoreceptors import assign_classes, spectral_sensitivities

__all__ = ["CLASSES", "RetinaLayout", "assign_classes", "available_layouts", "layouts",
           "make_layout", "register_layout", "spectral_sensitivities"]
