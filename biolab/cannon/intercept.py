"""Which limb goes for the ball, and where: the interception rule.

Each complex (left and right arm, left and right leg) has a *workspace*: its end effector's
positions in :data:`WORKSPACE_DRAWS` random reachable postures (the postures of the reaching
trials and of the cannon's aim points, :func:`biolab.control.sample_posture`, fixed seed). A
point's *reach gap* for a complex is its distance to the nearest of those positions. Given the
tracker's predicted flight, from :data:`MIN_LEAD_S` ahead (a reach needs time) until it comes
within :data:`FRONT_M` of the eyes' plane:

1. the points each complex reaches about as surely as the best (reach gap within
   :data:`GAP_SLACK_M` of the smallest of all) are candidates;
2. among them, the complex and point that ask the least mean speed of the end effector win:
   distance from where the effector is now to the point, over the time until the ball gets
   there. The earliest point gives the reach the least time; a limb chosen 0.4 s before the
   arrival (when the tracker is sure) that goes for it is still moving, off its goal, when the
   ball comes (30 shots with the networks: 22 intercepted with "the earliest of the best",
   26 with the least speed);
3. the complex aims its end effector at that point, timed to be there when the ball is.

The rule runs every vision frame; the choice of complex is kept once made, while its aim point
follows the improving prediction, but for one hand-over a shot: when the prediction carries the
kept limb's aim point beyond its reach and the rule, free to choose again, sends another limb
(:data:`biolab.cannon.loop.HANDOVER_GAP_M`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..control.evaluate import SPANS

#: Random postures per complex whose end-effector positions make its workspace.
WORKSPACE_DRAWS = 48
#: Reach gaps (m) this close to the smallest count as equally good (the least speed wins).
GAP_SLACK_M = 0.05
#: Shortest time ahead (s) for an interception point.
MIN_LEAD_S = 0.15
#: Interception points lie at least this far in front of the eyes (m, along the facing -y), as
#: the cannon's aimed points do (:data:`biolab.cannon.shots.FRONT_M`): the rule once took the
#: flight until it crossed the eyes' plane, and sent arms to points beside the shoulders, 3-12 cm
#: in front of it, where they lagged their plans by 9-13 cm (docs/cannon.md, "Meeting the ball in
#: front").
FRONT_M = 0.15
#: Prediction horizon (s) and its step.
HORIZON_S, STEP_S = 1.5, 0.01


@dataclass(frozen=True)
class Plan:
    """An interception: who, where (world, m), when (simulation time, s), and the point's reach
    gap ``distance`` (m) for that complex."""

    complex: str
    point: np.ndarray
    time: float
    distance: float


@dataclass(frozen=True)
class Workspace:
    """A complex's workspace: reachable end-effector positions (n, 3), m, world."""

    points: np.ndarray

    def gap(self, points: np.ndarray) -> np.ndarray:
        """Reach gap (m) of each of ``points`` (k, 3): distance to the nearest reachable position."""
        return np.sqrt(((points[:, None, :] - self.points[None]) ** 2).sum(-1)).min(axis=1)


def workspaces(body, seed: int = 0) -> dict[str, Workspace]:
    """Each complex's :class:`Workspace` (module docstring); leaves ``body`` reset."""
    from ..control import sample_posture
    from ..errors import BiolabError

    m, d = body.model, body.data
    rng = np.random.default_rng([seed, 0x1A7C])
    centres = {}
    for name in SPANS:
        g = body.group(name)
        points = []
        while len(points) < WORKSPACE_DRAWS:
            body.reset()
            try:
                sample_posture(m, d, g.joints, rng, span=SPANS[name])
            except BiolabError:    # a leg's rare run of 100 postures in the floor: draw again
                continue
            points.append(d.site_xpos[g.end_effector_site].copy())
        centres[name] = Workspace(np.array(points))
    body.reset()
    return centres


def plan(tracker, now: float, spaces: dict[str, Workspace], eyes_y: float, effectors: dict[str, np.ndarray],
         keep: str | None = None) -> Plan | None:
    """The interception for the tracker's predicted flight (module docstring).

    Parameters
    ----------
    tracker:
        A ready :class:`~biolab.cannon.perception.BallTracker`.
    now:
        Simulation time, s.
    spaces:
        :func:`workspaces`.
    eyes_y:
        World y of the eyes: the human faces -y; the flight is considered until it comes within
        :data:`FRONT_M` of this plane.
    effectors:
        Each complex's end-effector position now (world, m); the complexes of ``spaces`` at least.
    keep:
        The complex already chosen (only its aim point is updated), or None.

    Returns
    -------
    Plan or None
        None when no predicted point lies ahead in time and :data:`FRONT_M` in front of the eyes.
    """
    times = now + MIN_LEAD_S + np.arange(0.0, HORIZON_S, STEP_S)
    path = tracker.predict(times)
    past = np.flatnonzero(path[:, 1] >= eyes_y - FRONT_M)
    end = past[0] if len(past) else len(path)
    if end == 0:
        return None
    times, path = times[:end], path[:end]
    names = [keep] if keep else list(spaces)
    gaps = np.stack([spaces[name].gap(path) for name in names])          # (complexes, points)
    speed = np.stack([np.linalg.norm(path - np.asarray(effectors[name], float), axis=1) for name in names])
    speed = np.where(gaps <= gaps.min() + GAP_SLACK_M, speed / (times - now), np.inf)
    c, i = np.unravel_index(int(np.argmin(speed)), speed.shape)
    return Plan(names[c], path[i].copy(), float(times[i]), float(gaps[c, i]))
