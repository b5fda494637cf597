"""A cannon that fires balls at the human.

MuJoCo cannot add bodies to a compiled model, so the cannon owns a fixed pool of free-floating
balls (``BodyConfig.balls``), fired round robin. A ball in the pool is parked far from the scene,
weightless (``gravcomp = 1``) and without contacts; firing sets its radius, mass and inertia
(solid sphere), re-enables its contacts and gravity, and puts it at the muzzle with the launch
velocity. Balls collide with the body's collision geoms (limbs, hands, head), the stool and the
floor, so a limb in the way deflects them.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from ..errors import BiolabError, check_range
from .defaults import BALL_MASS, BALL_RADIUS

PARK = np.array([0.0, 30.0, 1.0])  # far behind the human, spaced 1 m apart along x
BALL_CONTYPE, BALL_CONAFFINITY = 1, 1


def add_cannon(spec: mujoco.MjSpec, muzzle, aim, balls: int) -> None:
    """Add the cannon (a barrel on a post, pointing from ``muzzle`` towards ``aim``) and its balls."""
    muzzle, aim = np.asarray(muzzle, float), np.asarray(aim, float)
    axis = (aim - muzzle) / np.linalg.norm(aim - muzzle)
    cannon = spec.worldbody.add_body(name="cannon", pos=list(muzzle))
    grey = [0.25, 0.27, 0.3, 1.0]
    cannon.add_geom(name="cannon_barrel", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[0.06, 0, 0],
                    fromto=list(np.r_[-0.5 * axis, -0.05 * axis]), rgba=grey, contype=0, conaffinity=0)
    cannon.add_geom(name="cannon_post", type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[0.04, 0, 0],
                    fromto=[-0.3 * axis[0], -0.3 * axis[1], -0.3 * axis[2], -0.3 * axis[0], -0.3 * axis[1],
                            -muzzle[2] + 0.04], rgba=grey, contype=0, conaffinity=0)
    cannon.add_site(name="cannon_muzzle", pos=[0, 0, 0], zaxis=list(axis), size=[0.01, 0, 0])
    for k in range(balls):
        ball = spec.worldbody.add_body(name=f"ball_{k}", pos=list(PARK + [k, 0, 0]), gravcomp=1.0)
        ball.add_freejoint(name=f"ball_{k}")
        ball.add_geom(name=f"ball_{k}", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[BALL_RADIUS, 0, 0],
                      mass=BALL_MASS, rgba=[0.9, 0.1, 0.1, 1], contype=0, conaffinity=0,
                      condim=3, friction=[0.5, 0.005, 0.0001])


@dataclass(frozen=True)
class Ball:
    """A fired ball: its body, geom and free joint in the model."""

    body: int
    geom: int
    joint: int

    def position(self, data: mujoco.MjData) -> np.ndarray:
        """World position of the ball's centre."""
        return data.xpos[self.body].copy()

    def velocity(self, model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
        """World linear velocity of the ball's centre."""
        adr = model.jnt_dofadr[self.joint]
        return data.qvel[adr:adr + 3].copy()


def ballistic_velocity(start, target, speed: float, gravity) -> np.ndarray:
    """Launch velocity of the given speed whose drag-free flight passes through ``target``.

    Solves ``|d - g t²/2| = v t`` for the shortest flight time t (the flat trajectory); d is the
    displacement. Raises BiolabError when the target is out of reach at that speed.
    """
    d = np.asarray(target, float) - np.asarray(start, float)
    g = np.asarray(gravity, float)
    gg = g @ g
    if gg == 0:
        return speed * d / np.linalg.norm(d)
    b = speed ** 2 + d @ g
    disc = b * b - gg * (d @ d)
    if disc < 0:
        raise BiolabError(f"cannon: the target is out of reach at {speed} m/s; fire faster (need about "
                          f"{np.sqrt(np.linalg.norm(d) * np.sqrt(gg)):.1f} m/s or more)")
    t = np.sqrt(2 * (b - np.sqrt(disc)) / gg)
    return (d - 0.5 * g * t * t) / t


class Cannon:
    """The cannon of a built body: ``fire`` launches the next ball of its pool.

    Parameters
    ----------
    model, data:
        The body's MuJoCo model and data (the cannon changes ball sizes and masses in ``model``).
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData):
        self.model, self.data = model, data
        self.muzzle_site = model.site("cannon_muzzle").id
        self.balls = [Ball(model.body(f"ball_{k}").id, model.geom(f"ball_{k}").id, model.joint(f"ball_{k}").id)
                      for k in range(sum(model.body(b).name.startswith("ball_") for b in range(model.nbody)))]
        self._next = 0
        self._scratch = mujoco.MjData(model)

    @property
    def muzzle(self) -> np.ndarray:
        """World position of the muzzle."""
        return self.data.site_xpos[self.muzzle_site].copy()

    def fire(self, speed: float, direction=None, target=None, radius: float = BALL_RADIUS,
             mass: float = BALL_MASS) -> Ball:
        """Launch a ball from the muzzle.

        Parameters
        ----------
        speed:
            Launch speed, m/s.
        direction, target:
            Exactly one: a launch direction (world), or a world point the ball's ballistic
            flight passes through (the flat solution).
        radius, mass:
            The ball's radius (m) and mass (kg); a solid sphere.

        Returns
        -------
        Ball
            The ball fired (the pool's oldest is reused when all are in flight).
        """
        speed = check_range("cannon", "speed", speed, 0.1, 100)
        radius = check_range("cannon", "radius", radius, 0.005, 0.3)
        mass = check_range("cannon", "mass", mass, 1e-3, 20)
        if (direction is None) == (target is None):
            raise BiolabError("cannon.fire: give exactly one of direction=(x,y,z) or target=(x,y,z)")
        m, d = self.model, self.data
        mujoco.mj_kinematics(m, d)
        start = self.muzzle
        if target is not None:
            velocity = ballistic_velocity(start, _vector("target", target), speed, m.opt.gravity)
        else:
            u = _vector("direction", direction)
            if np.linalg.norm(u) == 0:
                raise BiolabError("cannon.fire: direction must be non-zero")
            velocity = speed * u / np.linalg.norm(u)
        ball = self.balls[self._next]
        self._next = (self._next + 1) % len(self.balls)
        m.geom_size[ball.geom, 0] = radius
        m.geom_rbound[ball.geom] = radius
        m.geom_aabb[ball.geom] = [0, 0, 0, radius, radius, radius]
        m.body_mass[ball.body] = mass
        m.body_inertia[ball.body] = 0.4 * mass * radius ** 2
        m.body_gravcomp[ball.body] = 0.0
        m.geom_contype[ball.geom], m.geom_conaffinity[ball.geom] = BALL_CONTYPE, BALL_CONAFFINITY
        # Constraint scaling uses the bodies' inverse weights, which depend on the new mass.
        mujoco.mj_setConst(m, self._scratch)
        qadr, vadr = m.jnt_qposadr[ball.joint], m.jnt_dofadr[ball.joint]
        d.qpos[qadr:qadr + 7] = [*(start + velocity / np.linalg.norm(velocity) * radius), 1, 0, 0, 0]
        d.qvel[vadr:vadr + 6] = [*velocity, 0, 0, 0]
        mujoco.mj_forward(m, d)
        return ball

    def in_flight(self) -> list[Ball]:
        """The balls fired and not yet parked (their contacts on), oldest of the pool first."""
        return [b for b in self.balls if self.model.geom_contype[b.geom]]

    def park(self) -> None:
        """Return every ball to the pool (weightless, no contacts, at rest far away)."""
        m, d = self.model, self.data
        for k, ball in enumerate(self.balls):
            m.body_gravcomp[ball.body] = 1.0
            m.geom_contype[ball.geom] = m.geom_conaffinity[ball.geom] = 0
            qadr, vadr = m.jnt_qposadr[ball.joint], m.jnt_dofadr[ball.joint]
            d.qpos[qadr:qadr + 7] = [*(PARK + [k, 0, 0]), 1, 0, 0, 0]
            d.qvel[vadr:vadr + 6] = 0
        self._next = 0


def _vector(name: str, value) -> np.ndarray:
    v = np.asarray(value, dtype=float)
    if v.shape != (3,) or not np.isfinite(v).all():
        raise BiolabError(f"cannon.fire: {name}={value!r} must be three finite numbers x,y,z (metres)")
    return v
