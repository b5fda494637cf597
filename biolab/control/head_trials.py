"""The head-turn bar, measured: random gaze directions, error after the turn, drift over the hold.

Issue 4's bar for the neck: the head turns to a gaze direction within 2° in 0.5 s and holds it
upright for 10 s, with gravity and muscle dynamics. :func:`head_turn_trials` draws gaze
directions uniformly within the neck's range (yaw ±40°, pitch ±20° from straight ahead, see
:mod:`biolab.control.head`), starts each from the upright head at rest with the neck at its tone,
and records the error along the whole trial.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import mujoco
import numpy as np
from tqdm.auto import tqdm

from ..errors import check_range
from .head import PITCH_RANGE_DEG, YAW_RANGE_DEG, HeadController, gaze_direction, head_roll

#: Defaults in one place: time allowed for the turn and the hold after it (s), the bar (degrees),
#: and how often the error curve is kept (steps).
TURN_BAR_S, HOLD_S, BAR_DEG = 0.5, 10.0, 2.0
CURVE_EVERY = 10


@dataclass
class HeadTurnReport:
    """Outcome of :func:`head_turn_trials`, one entry per trial (degrees, seconds, activations).

    ``error_turn`` is the angle between the head's forward axis and the gaze direction
    ``turn_s`` after the start; ``error_hold_max`` its largest value over the hold that follows
    (``hold_s``), ``error_final`` its value at the end (the drift); ``roll_max`` the largest
    head roll over the hold; ``effort`` the mean activation of the neck muscles over the trial;
    ``residual_*`` the static optimisation's relative torque residual over its solves (empty
    for a voluntary DNN, which computes no torque to meet);
    ``curves`` the error every :data:`CURVE_EVERY` steps; ``ms_per_step`` the wall time of a
    control step (MuJoCo's step included).
    """

    yaw: list[float] = field(default_factory=list)
    pitch: list[float] = field(default_factory=list)
    error_turn: list[float] = field(default_factory=list)
    error_hold_max: list[float] = field(default_factory=list)
    error_final: list[float] = field(default_factory=list)
    roll_max: list[float] = field(default_factory=list)
    effort: list[float] = field(default_factory=list)
    residual_median: list[float] = field(default_factory=list)
    residual_p95: list[float] = field(default_factory=list)
    curves: list[np.ndarray] = field(default_factory=list)
    ms_per_step: list[float] = field(default_factory=list)
    turn_s: float = TURN_BAR_S
    hold_s: float = HOLD_S
    bar_deg: float = BAR_DEG
    timestep: float = 0.002
    every: int = 1
    yaw_range: float = YAW_RANGE_DEG
    pitch_range: float = PITCH_RANGE_DEG

    def summary(self) -> dict:
        """Medians and 95th percentiles over the trials."""
        def q(xs, p):
            return float(np.percentile(xs, p)) if len(xs) else None

        turn = np.asarray(self.error_turn)
        return {"trials": len(turn), "yaw_range_deg": self.yaw_range, "pitch_range_deg": self.pitch_range,
                "turn_s": self.turn_s, "hold_s": self.hold_s, "every": self.every,
                "error_turn_median_deg": q(turn, 50), "error_turn_p95_deg": q(turn, 95),
                "within_bar": float(np.mean(turn <= self.bar_deg)) if len(turn) else None,
                "error_hold_max_median_deg": q(self.error_hold_max, 50),
                "error_hold_max_p95_deg": q(self.error_hold_max, 95),
                "error_final_median_deg": q(self.error_final, 50), "error_final_p95_deg": q(self.error_final, 95),
                "roll_max_p95_deg": q(self.roll_max, 95),
                "effort_mean_activation": float(np.mean(self.effort)) if self.effort else None,
                "relative_residual_median": q(self.residual_median, 50),
                "relative_residual_p95": q(self.residual_p95, 95),
                "ms_per_step_median": q(self.ms_per_step, 50)}

    def __repr__(self) -> str:
        s = self.summary()
        if not s["trials"]:
            return "HeadTurnReport(no trials)"
        return (f"HeadTurnReport({s['trials']} trials, yaw ±{self.yaw_range:g}°, pitch ±{self.pitch_range:g}°: "
                f"error after {self.turn_s:g} s median {s['error_turn_median_deg']:.2f}°, 95th pct "
                f"{s['error_turn_p95_deg']:.2f}° ({100 * s['within_bar']:.0f}% within {self.bar_deg:g}°); "
                f"over the {self.hold_s:g} s hold max error median {s['error_hold_max_median_deg']:.2f}°, "
                f"final {s['error_final_median_deg']:.2f}°, roll 95th pct {s['roll_max_p95_deg']:.2f}°; "
                f"effort {s['effort_mean_activation']:.3f}; {s['ms_per_step_median']:.2f} ms/step)")

    def figure(self):
        """Error against time for every trial, and the errors after the turn against the targets."""
        import matplotlib.pyplot as plt

        fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.6))
        for c in self.curves:
            t = np.arange(len(c)) * CURVE_EVERY * self.timestep
            a.semilogy(t, np.maximum(c, 1e-3), lw=0.8)
        a.axhline(self.bar_deg, color="k", ls="--", lw=0.8)
        a.axvline(self.turn_s, color="k", ls=":", lw=0.8)
        a.set(xlabel="time (s)", ylabel="gaze error (deg)", title="head forward axis vs gaze")
        sc = b.scatter(self.yaw, self.pitch, c=self.error_turn, cmap="viridis", vmin=0, vmax=max(self.bar_deg, 1e-9))
        fig.colorbar(sc, ax=b, label=f"error after {self.turn_s:g} s (deg)")
        b.set(xlabel="yaw (deg, left +)", ylabel="pitch (deg, up +)", title="targets",
              xlim=(-YAW_RANGE_DEG - 2, YAW_RANGE_DEG + 2), ylim=(-PITCH_RANGE_DEG - 2, PITCH_RANGE_DEG + 2))
        fig.tight_layout()
        return fig

    def _repr_png_(self):
        from ..viz import figure_png

        return figure_png(self.figure())


def head_turn_trials(body, n: int = 20, seed: int = 0, hold_s: float = HOLD_S, turn_s: float = TURN_BAR_S,
                     yaw_range: float = YAW_RANGE_DEG, pitch_range: float = PITCH_RANGE_DEG,
                     controller_factory=HeadController, progress: bool = False, **controller) -> HeadTurnReport:
    """Turn the head to ``n`` random gaze directions with the neck muscles and hold each.

    Parameters
    ----------
    body
        A :class:`biolab.body.Body`; reset at every trial.
    n, seed
        Number of trials; gaze directions uniform in yaw ±``yaw_range``, pitch ±``pitch_range``
        (degrees; default and at most the neck's range, ±40° and ±20°), from
        ``numpy.random.default_rng(seed)``.
    hold_s, turn_s
        The hold after the turn and the time allowed for the turn (s).
    controller_factory
        ``factory(body, **controller)`` → an object with :class:`HeadController`'s ``step`` and
        ``error``; default :class:`HeadController`.
    controller
        Options of the controller (``omega``, ``floor``, ``every``, …).

    Returns
    -------
    HeadTurnReport
    """
    n = check_range("head_turn_trials", "n", n, 1, None, integer=True)
    hold_s = check_range("head_turn_trials", "hold_s", hold_s, 0, 600)
    turn_s = check_range("head_turn_trials", "turn_s", turn_s, 0.01, 10)
    yaw_range = check_range("head_turn_trials", "yaw_range", yaw_range, 0, YAW_RANGE_DEG)
    pitch_range = check_range("head_turn_trials", "pitch_range", pitch_range, 0, PITCH_RANGE_DEG)
    m, d = body.model, body.data
    neck = body.group("neck").actuators
    tone = body.neck_tone()
    rng = np.random.default_rng(seed)
    report = HeadTurnReport(turn_s=turn_s, hold_s=hold_s, timestep=m.opt.timestep, yaw_range=yaw_range,
                            pitch_range=pitch_range,
                            every=int(controller.get("every", 1)))
    turn_steps = int(round(turn_s / m.opt.timestep))
    steps = turn_steps + int(round(hold_s / m.opt.timestep))
    for _ in tqdm(range(n), desc="head turns", disable=not progress):
        yaw, pitch = rng.uniform(-yaw_range, yaw_range), rng.uniform(-pitch_range, pitch_range)
        body.reset()
        d.act[m.actuator_actadr[neck]] = tone
        d.ctrl[neck] = tone
        mujoco.mj_forward(m, d)
        head = controller_factory(body, **controller)
        gaze = gaze_direction(body, yaw, pitch)
        errors, rolls, effort, residuals = np.empty(steps), np.empty(steps), np.empty(steps), []
        solution = None
        start = time.perf_counter()
        for k in range(steps):
            cmd = head.step(d, gaze)
            if cmd.solution is not solution:
                solution = cmd.solution
                if solution.residual is not None:     # a voluntary DNN's commands have none
                    residuals.append(solution.relative_residual)
            errors[k], rolls[k] = head.error(d), head_roll(body, d)
            effort[k] = d.act[m.actuator_actadr[neck]].mean()
        report.ms_per_step.append(1e3 * (time.perf_counter() - start) / steps)
        hold = errors[turn_steps - 1:]
        report.yaw.append(float(yaw))
        report.pitch.append(float(pitch))
        report.error_turn.append(float(errors[turn_steps - 1]))
        report.error_hold_max.append(float(hold.max()))
        report.error_final.append(float(errors[-1]))
        report.roll_max.append(float(np.abs(rolls[turn_steps - 1:]).max()))
        report.effort.append(float(effort.mean()))
        if residuals:
            report.residual_median.append(float(np.median(residuals)))
            report.residual_p95.append(float(np.percentile(residuals, 95)))
        report.curves.append(errors[::CURVE_EVERY].copy())
    return report
