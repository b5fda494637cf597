"""Reaching and kicking episodes: a complex's end effector driven to a target sphere, recorded.

An episode follows :func:`biolab.control.reach_trials`' protocol for one trial: the body at rest
in a start posture with the neck at its tone, a minimum-jerk path of ``duration`` seconds from
the effector to the target, the error read ``settle`` seconds after the start. It differs in
what it keeps (the effector-to-target distance at every step, the group's mean activation, and
whole states at chosen instants, for pictures) and in who computes the controls: a *policy*.

A policy is anything with the signature of :meth:`biolab.control.Teacher.step`::

    policy(data, target, velocity, acceleration) -> Command

that sets the complex's controls and advances ``data`` by one MuJoCo step (``target``,
``velocity``, ``acceleration``: the path's point at that instant, metres and seconds). The default is the
teacher (``Teacher(...).step``); the motor networks' controller plugs in the same way.

The target is made visible: a red sphere (one of the cannon's parked balls, weightless and
without contacts, so it neither falls nor touches the limb) sits at the target, and both eyes
turn towards it (within their joint limits) before the episode starts.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import mujoco
import numpy as np
from tqdm.auto import tqdm

from ..body.groups import LIMBS, check_limb
from ..control import MinimumJerk, ReachReport, Teacher
from ..control.evaluate import REACH_DURATION_S, SETTLE_S, draw_start_and_target
from ..errors import BiolabError, check_range

#: A policy: ``policy(data, target, velocity, acceleration) -> Command``, advancing ``data`` one step.
Policy = Callable[..., Any]
#: Complexes that reach (arms) or kick (legs): the groups with a point end effector.
COMPLEXES = LIMBS
#: Default instants of the pictures' frames, seconds after the start.
FRAME_TIMES = (0.0, 0.3, 0.6, 1.0)


@dataclass(frozen=True)
class Reach:
    """One reach to perform: the complex, its start posture and the target.

    Attributes
    ----------
    group:
        ``left_arm``, ``right_arm``, ``left_leg`` or ``right_leg``.
    start_qpos:
        The whole body's ``qpos`` at the start (the complex in its start posture, the rest seated).
    target:
        World position the end effector should reach, metres.
    """

    group: str
    start_qpos: np.ndarray
    target: np.ndarray


def draw_reach(body, group: str, rng: np.random.Generator) -> Reach:
    """A random reachable target and start posture, drawn as :func:`biolab.control.reach_trials` draws them.

    The target is where the end effector is in a posture from :func:`~biolab.control.sample_posture`
    (the middle of the arm joints' ranges, the legs' whole range clear of contacts, in a posture
    the leg's muscles can hold: :func:`~biolab.control.evaluate.draw_target`); the start
    posture is a second draw. The same generator state gives the same trial as ``reach_trials``.
    """
    target = draw_start_and_target(body, check_limb(group, "reach"), rng)
    start = body.data.qpos.copy()
    body.reset()
    return Reach(group, start, target)


def teacher_policy(body, group: str) -> Policy:
    """The teacher of ``group`` holding the body's current posture as its rest posture
    (as :func:`biolab.control.reach_trials` builds it): its bound :meth:`~biolab.control.Teacher.step`."""
    g = body.group(check_limb(group, "reach"))
    m, d = body.model, body.data
    return Teacher(m, g.actuators, g.joints, g.end_effector_site,
                   rest=d.qpos[m.jnt_qposadr[g.joints]].copy()).step


def show_target(body, position) -> int:
    """Put a red sphere at ``position``: the cannon's last ball, parked (weightless, no contacts).

    Returns
    -------
    int
        Its geom id. It stays there while the body moves (no gravity, no contact, zero velocity);
        :meth:`biolab.body.Body.reset` parks it again.
    """
    position = np.asarray(position, float)
    if position.shape != (3,) or not np.isfinite(position).all():
        raise BiolabError(f"reach: target {position.tolist()} must be three finite numbers x,y,z (metres)")
    m, d = body.model, body.data
    ball = body.cannon.balls[-1]
    if m.body_gravcomp[ball.body] != 1.0 or m.geom_contype[ball.geom] or m.geom_conaffinity[ball.geom]:
        raise BiolabError("reach: the cannon's last ball is in flight; reset the body before showing a target")
    qadr, vadr = m.jnt_qposadr[ball.joint], m.jnt_dofadr[ball.joint]
    d.qpos[qadr:qadr + 7] = [*position, 1, 0, 0, 0]
    d.qvel[vadr:vadr + 6] = 0
    mujoco.mj_forward(m, d)
    return ball.geom


def look_at(body, point) -> None:
    """Turn both eyes onto ``point`` (world), each angle clipped to its joint's range."""
    m = body.model
    for eye in body.eyes():
        theta, phi = eye.angles_to(point)
        limits = [np.degrees(m.jnt_range[body.eye_joints[(eye.side, a)]]) for a in ("theta", "phi")]
        # rounded inwards, so the clipped angle passes set_gaze's range check
        theta, phi = (float(np.clip(v, np.ceil(lo * 1e6) / 1e6, np.floor(hi * 1e6) / 1e6))
                      for v, (lo, hi) in zip((theta, phi), limits))
        body.set_gaze(theta, phi, side=eye.side)


def start_reach(body, reach: Reach, visible: bool = True, tone=None) -> np.ndarray:
    """Put the body at rest in the reach's start posture, the neck's activations at their tone.

    Parameters
    ----------
    body, reach:
        The :class:`biolab.body.Body` (reset here) and the :class:`Reach`.
    visible:
        Show the target (:func:`show_target`) and turn the eyes to it (:func:`look_at`).
    tone:
        The neck's activations (default ``body.neck_tone()``; pass it to save its computation).

    Returns
    -------
    numpy.ndarray
        The neck tone, to hold as the neck's controls during the reach.
    """
    m, d = body.model, body.data
    body.reset()
    if reach.start_qpos.shape != d.qpos.shape:
        raise BiolabError(f"reach: start_qpos has {reach.start_qpos.size} values, the body's qpos {m.nq}")
    d.qpos[:] = reach.start_qpos
    mujoco.mj_forward(m, d)
    tone = body.neck_tone() if tone is None else tone
    d.act[m.actuator_actadr[body.group("neck").actuators]] = tone
    if visible:
        show_target(body, reach.target)
        look_at(body, reach.target)
    return tone


@dataclass
class State:
    """What a picture needs of an instant: time and MuJoCo's state vectors (copies)."""

    time: float
    qpos: np.ndarray
    qvel: np.ndarray
    act: np.ndarray
    ctrl: np.ndarray

    @classmethod
    def of(cls, data) -> "State":
        return cls(float(data.time), data.qpos.copy(), data.qvel.copy(), data.act.copy(), data.ctrl.copy())

    def restore(self, model, data) -> None:
        """Put this state into ``data`` and recompute positions, tendon paths and forces (``mj_forward``)."""
        data.time = self.time
        data.qpos[:], data.qvel[:], data.act[:], data.ctrl[:] = self.qpos, self.qvel, self.act, self.ctrl
        mujoco.mj_forward(model, data)


@dataclass
class ReachEpisode:
    """A recorded reach (arrays per simulation step, the start included).

    Attributes
    ----------
    reach:
        The :class:`Reach` performed.
    time:
        (T+1,) seconds since the start.
    effector:
        (T+1, 3) end-effector position, metres (world).
    distance:
        (T+1,) effector-to-target distance, metres.
    activation:
        (T+1,) mean activation of the complex's muscles.
    residual:
        (T,) the teacher's relative torque residual per step (NaN for a policy that reports none).
    duration:
        The minimum-jerk path's duration, seconds.
    frames:
        :class:`State` at the requested frame times.
    """

    reach: Reach
    time: np.ndarray
    effector: np.ndarray
    distance: np.ndarray
    activation: np.ndarray
    residual: np.ndarray
    duration: float
    frames: list[State] = field(default_factory=list)

    @property
    def group(self) -> str:
        return self.reach.group

    @property
    def start_distance(self) -> float:
        return float(self.distance[0])

    @property
    def final_error(self) -> float:
        """Distance at the end of the episode (``settle`` after the start), metres."""
        return float(self.distance[-1])

    def figure(self):
        """The distance to the target against time (:func:`biolab.reaching.plot_distances`)."""
        from .plots import plot_distances

        return plot_distances([self])

    def _repr_png_(self) -> bytes:
        from ..viz import figure_png

        return figure_png(self.figure())

    def __repr__(self) -> str:
        return (f"ReachEpisode({self.group}, {self.time[-1]:.2f} s, distance {100 * self.start_distance:.1f} cm → "
                f"{100 * self.final_error:.1f} cm, mean activation {self.activation.mean():.2f})")


def run_reach(body, reach: Reach, policy: Policy | None = None, duration: float = REACH_DURATION_S,
              settle: float = SETTLE_S, frame_times=(), visible: bool = True) -> ReachEpisode:
    """Perform ``reach`` on ``body`` under ``policy`` and record it.

    Parameters
    ----------
    body:
        A :class:`biolab.body.Body` (reset here, then put in the start posture).
    reach:
        The :class:`Reach` (e.g. from :func:`draw_reach`).
    policy:
        ``policy(data, target, velocity, acceleration) -> Command`` advancing ``data`` one step
        (module docstring); default :func:`teacher_policy` built at the start posture.
    duration, settle:
        The minimum-jerk path's duration and the episode's length, seconds.
    frame_times:
        Instants (seconds, within ``[0, settle]``) whose whole state is kept for pictures.
    visible:
        Show the target as a red sphere and turn the eyes to it (module docstring).

    Returns
    -------
    ReachEpisode
    """
    factory = teacher_policy if policy is None else (lambda body, group: policy)
    return _run(body, reach, factory, duration, settle, frame_times, visible)


def _run(body, reach: Reach, factory: Callable, duration: float, settle: float, frame_times,
         visible: bool) -> ReachEpisode:
    m, d = body.model, body.data
    g = body.group(check_limb(reach.group, "reach"))
    duration = check_range("reach", "duration", duration, 0.01, 10)
    settle = check_range("reach", "settle", settle, duration, 60)
    dt = m.opt.timestep
    steps = int(round(settle / dt))
    frame_steps = {}
    for t in frame_times:
        t = check_range("reach", "frame time", t, 0, settle)
        frame_steps.setdefault(int(round(t / dt)), len(frame_steps))
    neck, tone = body.group("neck").actuators, start_reach(body, reach, visible)
    policy = factory(body, reach.group)  # at the start posture: the teacher's rest posture
    start = d.site_xpos[g.end_effector_site].copy()
    path = MinimumJerk(start, reach.target, duration)
    adr = m.actuator_actadr[g.actuators]
    effector, activation, residual = [start], [d.act[adr].mean()], []
    frames = {}
    for k in range(steps + 1):
        if k in frame_steps:
            frames[frame_steps[k]] = State.of(d)
        if k == steps:
            break
        d.ctrl[neck] = tone
        cmd = policy(d, *path.at(k * dt))
        solution = getattr(cmd, "solution", None)
        residual.append(solution.relative_residual if solution is not None else np.nan)
        # mj_step leaves the positions of the state it started from: those of the state reached
        # (the next step recomputes them anyway, so the dynamics do not change)
        mujoco.mj_kinematics(m, d)
        effector.append(d.site_xpos[g.end_effector_site].copy())
        activation.append(d.act[adr].mean())
    effector = np.array(effector)
    return ReachEpisode(reach, np.arange(steps + 1) * dt, effector,
                        np.linalg.norm(effector - reach.target, axis=1), np.array(activation),
                        np.array(residual), duration, [frames[i] for i in sorted(frames)])


def reach_episodes(body, group: str, n: int = 4, seed: int = 0, policy_factory: Callable | None = None,
                   duration: float = REACH_DURATION_S, settle: float = SETTLE_S, frame_times=(),
                   progress: bool = False, visible: bool = True) -> tuple[list[ReachEpisode], ReachReport]:
    """``n`` random reaches of ``group`` (the trials of :func:`biolab.control.reach_trials` for
    the same seed), recorded, with their :class:`~biolab.control.ReachReport`.

    Parameters
    ----------
    policy_factory:
        ``policy_factory(body, group) -> policy``, called at each trial's start posture (the
        teacher keeps it as its rest posture); default :func:`teacher_policy`.
    duration, settle, frame_times, visible:
        As :func:`run_reach` (frames are kept for every trial).
    progress:
        Show a progress bar.

    Returns
    -------
    (list of ReachEpisode, ReachReport)
    """
    n = check_range("reach", "n", n, 1, 100000, integer=True)
    factory = teacher_policy if policy_factory is None else policy_factory
    rng = np.random.default_rng(seed)
    episodes, report = [], ReachReport(check_limb(group, "reach"))
    for _ in tqdm(range(n), desc=f"reach {group}", disable=not progress):
        reach = draw_reach(body, group, rng)
        episode = _run(body, reach, factory, duration, settle, frame_times, visible)
        episodes.append(episode)
        report.distance.append(episode.start_distance)
        report.final_error.append(episode.final_error)
        report.residual_median.append(float(np.median(episode.residual)))
        report.residual_p95.append(float(np.percentile(episode.residual, 95)))
        report.effort.append(float(episode.activation[1:].mean()))
    return episodes, report

