"""The cannon loop's two solvers against their plain versions, side by side in one process.

What is measured
----------------
- **static optimisation**: the neck's problems (72 muscles, 21 DOFs, its equality constraints)
  recorded along a head turn of ``HeadController(every=5)`` to a gaze 25° left and 10° down, the
  gaze moved by 1° every 10 steps as the cannon's eyes move it; each problem solved by
  :func:`biolab.control.solve_activations` warm-started from the previous problem's solution
  (the loop's path: DAQP from the last multipliers), by DAQP from scratch, and by SciPy's BVLS
  from scratch (``solver="bvls"``), interleaved; medians of the per-problem times, and the
  largest activation difference from BVLS's.
- **tracker fit**: :class:`biolab.cannon.BallTracker`'s robust least squares on a synthetic flight
  (0.5° line-of-sight noise, 3% familiar-size distances, 40 frames), refitted after every frame
  as the loop does, by its own Levenberg-Marquardt and by SciPy's ``least_squares`` on the same
  residuals and closed-form Jacobian (the fit it replaced), interleaved; median wall time of a
  whole flight's fits, and the largest difference of the predicted arrival.

Both under BLAS on one thread, as in the loop. ``ratio`` = plain time / the loop's time (> 1: the
loop's version is faster). No bar: these are the pieces behind the loop's real-time factor
(``bench_cannon``).

Run: ``.venv/bin/python benchmarks/bench_solvers.py [--quick] [--json PATH]``.
"""

from __future__ import annotations

import statistics
import sys
import time

import common

ROUNDS = 5


def _neck_problems(turn_steps: int):
    import mujoco

    import biolab.control.teacher as teacher_module
    from biolab.body import build_body
    from biolab.control import HeadController, gaze_direction

    body = build_body()
    body.reset()
    mujoco.mj_forward(body.model, body.data)
    problems = []
    solve = teacher_module.solve_activations

    def record(*args, **kwargs):
        problems.append((args, {k: v for k, v in kwargs.items() if k != "start"}))
        return solve(*args, **kwargs)

    teacher_module.solve_activations = record
    try:
        head = HeadController(body, every=5)
        for step in range(turn_steps):
            yaw = min(25.0, step // 10)      # the gaze moves on every 10 steps (a vision frame)
            head.step(body.data, gaze_direction(body, yaw, -10.0 * yaw / 25.0))
    finally:
        teacher_module.solve_activations = solve
    return problems


def _static_opt(quick: bool) -> dict:
    import numpy as np

    from biolab.control import solve_activations

    problems = _neck_problems(150 if quick else 400)
    warm, daqp, bvls, diff = [], [], [], 0.0
    previous = None
    for args, kwargs in problems:
        start = time.perf_counter()
        a = solve_activations(*args, **kwargs, start=previous)
        warm.append(time.perf_counter() - start)
        start = time.perf_counter()
        b = solve_activations(*args, **kwargs)
        daqp.append(time.perf_counter() - start)
        start = time.perf_counter()
        c = solve_activations(*args, **kwargs, solver="bvls")
        bvls.append(time.perf_counter() - start)
        diff = max(diff, float(np.abs(a.activation - c.activation).max()), float(np.abs(b.activation - c.activation).max()))
        previous = a
    w, d, c = (statistics.median(t) for t in (warm, daqp, bvls))
    return {"problems": len(problems), "warm_ms": round(1e3 * w, 3), "daqp_scratch_ms": round(1e3 * d, 3),
            "scratch_ms": round(1e3 * c, 3), "ratio": round(c / w, 2), "max_activation_diff": diff}


def _flight(np):
    g = np.array([0.0, 0.0, -9.81])
    p0, v0 = np.array([0.0, 2.5, 1.3]), np.array([0.1, -3.0, 1.5])
    eyes = np.array([[0.0315, 0.0, 1.2], [-0.0315, 0.0, 1.2]])
    rng = np.random.default_rng(0)
    frames = []
    for t in np.arange(0.0, 0.8, 0.02):
        ball = p0 + v0 * t + 0.5 * g * t * t
        u = ball - eyes
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        u += rng.normal(0.0, np.radians(0.5) / np.sqrt(2), u.shape)
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        frames.append((t, eyes, u, np.linalg.norm(ball - eyes, axis=1) * (1 + 0.03 * rng.normal(size=2))))
    return g, frames


def _fits(g, frames, scipy: bool):
    from biolab.cannon import BallTracker

    class Plain(BallTracker):
        """The same fit, solved by SciPy's ``least_squares``."""

        _robust_fit = common.scipy_tracker_fit

    tracker = (Plain if scipy else BallTracker)(g)
    start = time.perf_counter()
    for frame in frames:
        tracker.add(*frame)
        if tracker.ready:
            tracker.fit()
    return time.perf_counter() - start, tracker.predict([0.9])[0]


def _tracker(quick: bool) -> dict:
    import numpy as np

    g, frames = _flight(np)
    own, plain, diff = [], [], 0.0
    for _ in range(2 if quick else ROUNDS):
        t_own, p_own = _fits(g, frames, False)
        t_plain, p_plain = _fits(g, frames, True)
        own.append(t_own)
        plain.append(t_plain)
        diff = max(diff, float(np.linalg.norm(p_own - p_plain)))
    c, p = statistics.median(own), statistics.median(plain)
    return {"frames": len(frames), "own_ms": round(1e3 * c, 2), "scipy_ms": round(1e3 * p, 2),
            "ratio": round(p / c, 2), "max_prediction_diff_m": diff}


def run(quick: bool = False) -> dict:
    from threadpoolctl import threadpool_limits

    with threadpool_limits(1, user_api="blas"):      # as the loop runs them (CannonLoop.shoot)
        return {"static_opt": _static_opt(quick), "tracker": _tracker(quick), "load_avg": common.load_avg()}


def table(res: dict) -> str:
    s, t = res["static_opt"], res["tracker"]
    return "\n".join([
        "| solver | the loop's | plain | ratio (plain / loop's) | agreement |",
        "|---|---|---|---|---|",
        f"| neck static optimisation ({s['problems']} problems), ms each | {s['warm_ms']:.3f} (DAQP, warm; "
        f"{s['daqp_scratch_ms']:.3f} from scratch) | {s['scratch_ms']:.3f} (SciPy BVLS from scratch) | {s['ratio']:.2f} | "
        f"activations within {s['max_activation_diff']:.1e} |",
        f"| tracker fits over a {t['frames']}-frame flight, ms | {t['own_ms']:.1f} (its own Levenberg-Marquardt) | "
        f"{t['scipy_ms']:.1f} (SciPy least_squares) | {t['ratio']:.2f} | "
        f"arrival within {1e3 * t['max_prediction_diff_m']:.3f} mm |"])


def summary_rows(res: dict) -> list[str]:
    """Rows of ``run.py``'s summary table (benchmark | measured | bar | result)."""
    return [f"| the loop's static optimisation / SciPy BVLS from scratch, speed-up | {res['static_opt']['ratio']:.2f} | "
            "(reference) | — |",
            f"| the tracker's own fit / SciPy least_squares, speed-up | {res['tracker']['ratio']:.2f} | "
            "(reference) | — |"]


def heading(res: dict) -> str:
    """Heading of this benchmark's section in ``run.py``'s report (its table is :func:`table`)."""
    return "The cannon loop's solvers against their plain versions"


def main(argv=None) -> int:
    return common.main(argv, __doc__, lambda a: run(a.quick), table)


if __name__ == "__main__":
    sys.exit(main())
