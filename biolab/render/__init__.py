"""Rendering: scenes in, ONVs out (the ``retina`` Mitsuba sensor lives in ``plugins/retina.py``)."""

from .optic_nerve import OpticNerve
from .renderer import RetinaRenderer, render_onv
from .scene import SceneObjects, load_scene

__all__ = ["OpticNerve", "RetinaRenderer", "SceneObjects", "load_scene", "render_onv"]
