"""Gymnasium environments of the lab, registered on import.

Example
-------
>>> import gymnasium
>>> import biolab.envs  # registers the ids below
>>> env = gymnasium.make("biolab/Foveation-v0", spp=1)
>>> obs, info = env.reset(seed=0)

Registered ids (keyword arguments of ``gymnasium.make`` go to the class):

``biolab/Foveation-v0``
    :class:`~biolab.envs.foveation.FoveationEnv`: turn both eyes onto a sphere, seeing their ONVs.

``biolab/Reaching-v0``
    :class:`~biolab.envs.reaching.ReachingEnv`: drive a hand (or foot) to a red sphere with the
    complex's muscles, seeing both retinas' ONVs of the live body scene.

``biolab/Cannon-v0``
    :class:`~biolab.envs.cannon.CannonEnv`: intercept the cannon's balls with the limbs, seeing
    them only through both retinas; the eyes and the limbs' muscles are the action.

``gymnasium.make("biolab.envs:biolab/Foveation-v0")`` imports this module itself.
"""

from __future__ import annotations

import gymnasium

from .cannon import CannonEnv
from .foveation import FoveationEnv
from .reaching import ReachingEnv

__all__ = ["CannonEnv", "FoveationEnv", "ReachingEnv"]

gymnasium.register(id="biolab/Foveation-v0", entry_point="biolab.envs.foveation:FoveationEnv")
gymnasium.register(id="biolab/Reaching-v0", entry_point="biolab.envs.reaching:ReachingEnv")
gymnasium.register(id="biolab/Cannon-v0", entry_point="biolab.envs.cannon:CannonEnv")
