"""The cannon demo: balls shot at the seated human, seen only through its retinas, intercepted by its limbs.

>>> from biolab.cannon import CannonLoop, default_models, run_cannon
>>> from biolab.train import load_model
>>> left, right = (load_model(p) for p in default_models())   # made and cached on first use
>>> loop = CannonLoop(left, right, seed=0)
>>> loop.shoot(0)                       # ShotResult: intercepted?, by which limb, errors, effort
>>> run_cannon(loop, 100, "out/cannon")  # CannonReport; files, resume, video (biolab.cannon.run)
"""

from .familiar_size import FamiliarSize
from .intercept import Plan, Workspace, plan, workspaces
from .loop import DEFAULTS, CannonLoop, FrameLog, ShotResult, check_models
from .models import default_models
from .perception import (BallTracker, Foveation, OracleFoveation, fovea_mask, foveal_red, lead, look_at, sight_lines,
                         triangulate, yoke)
from .run import CannonReport, load_report, networks_online, run_cannon
from .shots import AIM_SHARES, FLIGHT_TIME_S, Shot, draw_shot

__all__ = ["AIM_SHARES", "BallTracker", "CannonLoop", "CannonReport", "DEFAULTS", "FLIGHT_TIME_S", "FamiliarSize", "Foveation",
           "FrameLog", "OracleFoveation", "Plan", "Shot", "ShotResult", "Workspace", "check_models", "default_models",
           "draw_shot", "fovea_mask", "foveal_red", "lead", "load_report", "look_at", "networks_online", "plan", "run_cannon", "sight_lines", "triangulate", "workspaces",
           "yoke"]
