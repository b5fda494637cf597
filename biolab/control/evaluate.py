"""How well the teacher does what it is asked: reaches across the workspace, with its residuals.

The figures reported (and the issue's bounds) are those of :func:`reach_trials`; docs/motor_control.md gives
the command and the measured values.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np
from tqdm.auto import tqdm

from .teacher import MinimumJerk, Teacher
from .workspace import sample_posture

#: Defaults in one place: reach duration (s) and the time allowed to arrive (s), the spans of
#: each joint range postures are drawn from (legs use their whole range, rejecting postures that
#: put a foot in the floor or a thigh in the stool).
REACH_DURATION_S = 0.6
SETTLE_S = 1.0
SPANS = {"left_arm": (0.3, 0.7), "right_arm": (0.3, 0.7), "left_leg": (0.0, 1.0), "right_leg": (0.0, 1.0)}
#: The reachable workspace is where the complex's muscles can hold the end effector: a target
#: posture is kept when a teacher holding it from rest (zero activations, the posture as its
#: rest posture) leaves the end effector within HOLD_TOLERANCE_M after HOLD_S, and drawn again
#: otherwise, up to HOLD_ATTEMPTS times. The legs' muscles cannot hold about two thirds of the
#: postures of their whole ranges (seated, a thigh raised off the stool sinks: hip flexion needs
#: up to 85 N·m, myo_sim's flexors give about 50 near 90°); the arms' hold every one drawn (30 of
#: 30, within 0.03 cm), so the check, half a trial's simulation per draw, is made for the legs only.
HOLD_S = 0.5
HOLD_TOLERANCE_M = 0.015
HOLD_ATTEMPTS = 50
HOLD_CHECKED = ("left_leg", "right_leg")


@dataclass
class ReachReport:
    """Outcome of :func:`reach_trials` (or of a motor-DNN evaluation): one entry per trial.

    Distances in m, times in s. ``residual_*`` are the teacher's (empty for a policy without a
    static optimisation); ``arrival`` is the time after the start from which the error stays
    below ``bar`` (``inf`` when it never does), filled when a bar is given; ``after_push`` the
    largest error from a push's start on (a pushed evaluation's, else empty).
    """

    group: str
    distance: list[float] = field(default_factory=list)
    final_error: list[float] = field(default_factory=list)
    residual_median: list[float] = field(default_factory=list)
    residual_p95: list[float] = field(default_factory=list)
    effort: list[float] = field(default_factory=list)
    arrival: list[float] = field(default_factory=list)
    after_push: list[float] = field(default_factory=list)
    bar: float | None = None

    def summary(self) -> dict:
        """Medians and 95th percentiles over trials (None for what was not recorded)."""
        def f(xs, q):
            if not len(xs):
                return None
            # Arrival times may be inf (never arrived): interpolating inf with inf gives nan.
            return float(np.percentile(xs, q, method="nearest" if np.isinf(xs).any() else "linear"))

        out = {"group": self.group, "trials": len(self.final_error),
               "distance_median_m": f(self.distance, 50),
               "final_error_median_m": f(self.final_error, 50),
               "final_error_p95_m": f(self.final_error, 95),
               "relative_residual_median": f(self.residual_median, 50),
               "relative_residual_p95": f(self.residual_p95, 95),
               "effort_mean_activation": float(np.mean(self.effort))}
        if self.after_push:
            out.update(after_push_median_m=f(self.after_push, 50), after_push_p95_m=f(self.after_push, 95))
        if self.bar is not None:
            out.update(bar_m=self.bar, within_bar=float(np.mean(np.asarray(self.final_error) <= self.bar)),
                       arrival_median_s=f(self.arrival, 50))
        return out


def draw_posture(body, group: str, rng: np.random.Generator) -> None:
    """Reset ``body`` and put ``group`` at rest in a random posture (:func:`~biolab.control.sample_posture`
    within :data:`SPANS`, joint couplings satisfied, clear of contacts; ``mj_forward`` has run)."""
    body.reset()
    sample_posture(body.model, body.data, body.group(group).joints, rng, span=SPANS[group])


def holds(body, group: str) -> bool:
    """Whether ``group``'s muscles hold its end effector where the current posture puts it
    (:data:`HOLD_S`, :data:`HOLD_TOLERANCE_M`); the state is left as the hold ends."""
    from .policy import MOTOR_TONE

    m, d = body.model, body.data
    g = body.group(group)
    target = d.site_xpos[g.end_effector_site].copy()
    teacher = Teacher(m, g.actuators, g.joints, g.end_effector_site, rest=d.qpos[m.jnt_qposadr[g.joints]].copy(),
                      rest_activation=MOTOR_TONE, warm_start=True)
    tone, neck = body.neck_tone(), body.group("neck").actuators
    d.act[m.actuator_actadr[neck]] = tone
    for _ in range(int(round(HOLD_S / m.opt.timestep))):
        d.ctrl[neck] = tone
        teacher.step(d, target)
    return bool(np.linalg.norm(d.site_xpos[g.end_effector_site] - target) <= HOLD_TOLERANCE_M)


def draw_target(body, group: str, rng: np.random.Generator, held: bool = True) -> np.ndarray:
    """A reachable target of ``group``: its end effector's position in a random posture
    (:func:`draw_posture`) that, with ``held``, its muscles can hold (:func:`holds`, for the
    complexes in :data:`HOLD_CHECKED`)."""
    from ..errors import BiolabError

    site = body.group(group).end_effector_site
    for _ in range(HOLD_ATTEMPTS):
        draw_posture(body, group, rng)
        target = body.data.site_xpos[site].copy()
        if not held or group not in HOLD_CHECKED or holds(body, group):
            return target
    raise BiolabError(f"no posture of {group} its muscles can hold in {HOLD_ATTEMPTS} draws")


def draw_start_and_target(body, group: str, rng: np.random.Generator, held: bool = True) -> np.ndarray:
    """Draw a reachable target (:func:`draw_target`), then put ``group`` at rest in a second random
    posture (:func:`draw_posture`, the next draws from ``rng``: held or not); the target."""
    target = draw_target(body, group, rng, held)
    draw_posture(body, group, rng)
    return target


def start_random_reach(body, group: str, rng: np.random.Generator, tone: np.ndarray | None = None) -> np.ndarray:
    """Put ``body`` at rest in a random start posture of ``group`` and return a random target.

    Postures from :func:`draw_start_and_target`; the neck's activations and controls are set to
    its tone (``tone``, default :meth:`~biolab.body.Body.neck_tone`), which holds the head upright.
    """
    m, d = body.model, body.data
    target = draw_start_and_target(body, group, rng)
    neck = body.group("neck").actuators
    tone = body.neck_tone() if tone is None else tone
    d.act[m.actuator_actadr[neck]] = tone
    d.ctrl[neck] = tone
    return target


def draw_reach(body, group: str, rng: np.random.Generator, tone: np.ndarray | None = None,
               attempts: int = 10) -> np.ndarray:
    """:func:`start_random_reach`, drawn again when a posture clear of contacts is not found (a
    leg's whole range has many postures with the foot in the floor), up to ``attempts`` times;
    the draws come from ``rng`` in order, so a stream of reaches stays a function of its seed.
    The motor DNNs' data and their evaluation draw their reaches with it."""
    from ..errors import BiolabError

    for _ in range(attempts - 1):
        try:
            return start_random_reach(body, group, rng, tone)
        except BiolabError:
            pass
    return start_random_reach(body, group, rng, tone)


def reach_trials(body, group: str, n: int = 10, seed: int = 0, duration: float = REACH_DURATION_S,
                 settle: float = SETTLE_S, progress: bool = False) -> ReachReport:
    """Reach from random reachable postures to random reachable targets with the teacher.

    Each trial draws a target posture and a start posture of the group's joints
    (:func:`~biolab.control.sample_posture`, shoulder rhythm and knee couplings satisfied,
    clear of contacts; a leg's target posture one its muscles can hold, :func:`draw_target`),
    puts the body in the start posture at rest with the neck at its tone, then follows a
    minimum-jerk path of ``duration`` seconds to the target's end-effector position and holds
    it; the error is measured ``settle`` seconds after the start.

    Parameters
    ----------
    body
        A :class:`biolab.body.Body`.
    group
        ``left_arm``, ``right_arm``, ``left_leg`` or ``right_leg``.
    n, seed
        Number of trials and the seed of the postures drawn.
    """
    m, d = body.model, body.data
    g = body.group(group)
    rng = np.random.default_rng(seed)
    tone, neck = body.neck_tone(), body.group("neck").actuators
    report = ReachReport(group)
    steps = int(round(settle / m.opt.timestep))
    for _ in tqdm(range(n), desc=f"reach {group}", disable=not progress):
        target = start_random_reach(body, group, rng, tone)
        teacher = Teacher(m, g.actuators, g.joints, g.end_effector_site,
                          rest=d.qpos[m.jnt_qposadr[g.joints]].copy())
        start = d.site_xpos[g.end_effector_site].copy()
        path = MinimumJerk(start, target, duration)
        residuals, effort = [], []
        for k in range(steps):
            d.ctrl[neck] = tone
            cmd = teacher.step(d, *path.at(k * m.opt.timestep))
            residuals.append(cmd.solution.relative_residual)
            effort.append(cmd.solution.activation.mean())
        report.distance.append(float(np.linalg.norm(target - start)))
        report.final_error.append(float(np.linalg.norm(target - d.site_xpos[g.end_effector_site])))
        report.residual_median.append(float(np.median(residuals)))
        report.residual_p95.append(float(np.percentile(residuals, 95)))
        report.effort.append(float(np.mean(effort)))
    return report
