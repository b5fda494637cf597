"""The cannon demo: balls shot at the seated human, seen only through its retinas, intercepted by its limbs.

>>> from biolab.cannon import CannonLoop
>>> loop = CannonLoop(left_model, right_model, seed=0)
>>> loop.shoot(0)                       # ShotResult: intercepted?, by which limb, errors, effort
"""

from .intercept import Plan, Workspace, plan, workspaces
from .loop import DEFAULTS, CannonLoop, FrameLog, ShotResult, check_models
from .perception import BallTracker, Foveation, sight_lines, triangulate
from .shots import AIM_SHARES, FLIGHT_TIME_S, Shot, draw_shot

__all__ = ["AIM_SHARES", "BallTracker", "CannonLoop", "DEFAULTS", "FLIGHT_TIME_S", "Foveation", "FrameLog", "Plan",
           "Shot", "ShotResult", "Workspace", "check_models", "draw_shot", "plan", "sight_lines", "triangulate", "workspaces"]
