"""What the cannon fires: a ball through a point the human can reach, at a random speed.

Shot ``k`` of a run draws everything from ``numpy.random.default_rng([seed, k])``:

1. the complex it is aimed at (:data:`AIM_SHARES`: arms more often than legs, as in the paper's
   Fig. 8, where the arms do most of the catching);
2. the point the ball's flight passes through: where that complex's end effector is in a
   random posture (:func:`biolab.control.evaluate.draw_start_and_target`, the targets of the
   reaching trials without their check that the muscles can hold the posture: a ball is met on
   the way), redrawn until it lies at least :data:`FRONT_M` in front of the eyes (a ball aimed
   beside or behind the shoulder would pass the head first);
3. the flight time to that point, uniform in ``flight_time_s``; with the muzzle's position and
   gravity it fixes the launch velocity (the unique drag-free parabola), so speeds and
   directions are random too (3.3-5.4 m/s over 100 shots from the default cannon, 2.5 m ahead of the head;
   the flights peak below 2 m, within the eyes' upward range).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import BiolabError, check_range

#: Share of the shots aimed at each complex's workspace.
AIM_SHARES = {"left_arm": 0.35, "right_arm": 0.35, "left_leg": 0.15, "right_leg": 0.15}
#: How far in front of the eyes (along the body's facing direction, -y) an aimed point must lie, metres.
FRONT_M = 0.15
#: Flight time from the muzzle to the aimed point, seconds (uniform).
FLIGHT_TIME_S = (0.7, 1.0)


@dataclass(frozen=True)
class Shot:
    """One ball to fire.

    Attributes
    ----------
    index:
        Its number in the run (its generator is ``default_rng([seed, index])``).
    aim:
        The complex whose workspace the aimed point lies in.
    point:
        World point (m) the flight passes through.
    flight_time:
        Seconds from the muzzle to ``point``.
    velocity:
        Launch velocity (m/s, world).
    """

    index: int
    aim: str
    point: np.ndarray
    flight_time: float
    velocity: np.ndarray

    @property
    def speed(self) -> float:
        """Launch speed, m/s."""
        return float(np.linalg.norm(self.velocity))


def draw_shot(body, seed: int, index: int, flight_time_s=FLIGHT_TIME_S) -> Shot:
    """Shot ``index`` of the run with ``seed`` (module docstring); leaves ``body`` reset.

    Parameters
    ----------
    body:
        The :class:`biolab.body.Body` (its muzzle, gravity and reachable postures).
    seed, index:
        The run's seed and the shot's number.
    flight_time_s:
        (lo, hi) flight time to the aimed point, seconds.
    """
    from ..control.evaluate import draw_start_and_target

    lo, hi = (check_range("cannon", "flight time", float(v), 0.1, 10.0) for v in flight_time_s)
    if lo > hi:
        raise BiolabError(f"cannon: flight_time_s={tuple(flight_time_s)} must be (lo, hi) with lo <= hi")
    rng = np.random.default_rng([seed, index])
    names = list(AIM_SHARES)
    aim = names[rng.choice(len(names), p=np.array(list(AIM_SHARES.values())))]
    body.reset()
    eyes_y = body.head_pose()[1, 3]
    for _ in range(100):
        try:
            point = draw_start_and_target(body, aim, rng, held=False)
        except BiolabError:        # a leg's rare run of 100 postures in the floor: draw again
            continue
        if point[1] <= eyes_y - FRONT_M:
            break
    else:  # pragma: no cover - the workspaces reach well in front of the eyes
        raise BiolabError(f"cannon: no reachable point of {aim} lies {FRONT_M} m in front of the eyes")
    body.reset()
    flight = float(rng.uniform(lo, hi))
    return Shot(index, aim, point, flight, launch_velocity(body, point, flight))


def launch_velocity(body, point, flight_time: float) -> np.ndarray:
    """The launch velocity whose drag-free flight reaches ``point`` after ``flight_time`` seconds.

    :meth:`biolab.body.cannon.Cannon.fire` starts the ball one radius ahead of the muzzle along
    the launch direction, which depends on the velocity: a few fixed-point passes settle it.
    """
    from ..body.defaults import BALL_RADIUS

    g = body.model.opt.gravity
    muzzle = body.cannon.muzzle
    start = muzzle
    for _ in range(8):
        velocity = (np.asarray(point, float) - start - 0.5 * g * flight_time ** 2) / flight_time
        start = muzzle + velocity / np.linalg.norm(velocity) * BALL_RADIUS
    return velocity
