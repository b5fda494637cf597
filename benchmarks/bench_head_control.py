"""Cost of a head-control step (``HeadController.step``) against a bare ``mj_step``, side by side.

What is measured
----------------
Wall seconds per 2 ms step of the seated body (72 neck muscles, the neck at its tone) while
the head turns to a gaze direction 25° left and 10° down and holds it, for

- ``mj_step``: the physics alone (the neck's controls left at the tone);
- ``every1``: ``HeadController`` solving its static optimisation every step (the default);
- ``every2``, ``every5``: solving every 2nd / 5th step, the controls in between driving the
  muscles towards the last solution (``HeadController(every=k)``);

interleaved in rounds of ``STEPS`` steps from the same upright start, medians over rounds, and
the ratio to ``mj_step``. ``error_deg`` is the gaze error at the end of a round (0.6 s after the
target was given). ``realtime`` is simulated seconds per wall second. No bar: the loop of the
cannon demo runs at 2 ms physics steps, so ``realtime`` < 1 says the control is slower than
real time on this machine.

Run: ``.venv/bin/python benchmarks/bench_head_control.py [--quick] [--json PATH]``.
"""

from __future__ import annotations

import statistics
import sys
import time

import common

VARIANTS = {"mj_step": None, "every1": 1, "every2": 2, "every5": 5}


def _round(body, every, steps):
    import mujoco

    from biolab.control import HeadController, gaze_direction

    m, d = body.model, body.data
    neck = body.group("neck").actuators
    body.reset()
    tone = body.neck_tone()
    d.act[m.actuator_actadr[neck]] = tone
    d.ctrl[neck] = tone
    mujoco.mj_forward(m, d)
    head = HeadController(body, every=every or 1)
    gaze = gaze_direction(body, 25.0, -10.0)
    head.aim(d, gaze)
    start = time.perf_counter()
    for _ in range(steps):
        if every is None:
            mujoco.mj_step(m, d)
        else:
            head.step(d, gaze)
    return (time.perf_counter() - start) / steps, head.error(d)


def run(quick: bool = False) -> dict:
    from biolab.body import build_body

    steps, rounds = (50, 1) if quick else (300, 5)
    body = build_body()
    times = {n: [] for n in VARIANTS}
    errors = {}
    for _ in range(rounds):
        for name, every in VARIANTS.items():
            t, e = _round(body, every, steps)
            times[name].append(t)
            errors[name] = e
    med = {n: statistics.median(t) for n, t in times.items()}
    dt = body.model.opt.timestep
    return {"steps_per_round": steps, "rounds": rounds, "timestep": dt,
            "ms_per_step": {n: round(1e3 * v, 3) for n, v in med.items()},
            "ratio_to_mj_step": {n: round(v / med["mj_step"], 2) for n, v in med.items()},
            "realtime": {n: round(dt / v, 3) for n, v in med.items()},
            "error_deg": {n: round(e, 3) for n, e in errors.items() if n != "mj_step"}}


def table(res: dict) -> str:
    rows = ["| variant | ms per 2 ms step | ratio to mj_step | real-time factor | gaze error at the end (deg) |",
            "|---|---|---|---|---|"]
    for n in VARIANTS:
        err = res["error_deg"].get(n)
        rows.append(f"| {n} | {res['ms_per_step'][n]:.3f} | {res['ratio_to_mj_step'][n]:.2f} | "
                    f"{res['realtime'][n]:.2f} | {'—' if err is None else f'{err:.2f}'} |")
    return "\n".join(rows)


def summary_rows(res: dict) -> list[str]:
    """Rows of ``run.py``'s summary table (benchmark | measured | bar | result)."""
    r = res["ratio_to_mj_step"]
    return [f"| head-control step (neck teacher, every step / every 5th) / bare `mj_step` | "
            f"{r['every1']:.2f} / {r['every5']:.2f} | (reference) | — |"]


def heading(res: dict) -> str:
    """Heading of this benchmark's section in ``run.py``'s report (its table is :func:`table`)."""
    return "Head control step (neck muscles, 2 ms)"


def main(argv=None) -> int:
    return common.main(argv, __doc__, lambda a: run(a.quick), table)


if __name__ == "__main__":
    sys.exit(main())
