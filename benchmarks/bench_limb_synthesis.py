"""Limb vision synthesis: samples per second, and how much of a sample is the render.

What is measured
----------------
Wall milliseconds per left-arm sample of ``biolab synth limb``'s sampler (ideal foveation, spp 1)
against its two parts, interleaved in one process in rounds of ``SAMPLES`` each:

- ``sample``: :meth:`biolab.data.limb.LimbSampler.chunk` (draw a foveatable target and a posture
  part of the way there, show the sphere, turn the eyes, sync the body scene and render both
  retinas, fill the arrays);
- ``draw``: :func:`biolab.data.limb.draw_articulation` alone (MuJoCo postures, contact checks and
  joint couplings);
- ``frame``: the bridge's frame alone on a new arm posture (pose sync, BVH rebuild and both
  retinas in one kernel call), what batching renders could at best speed up.

Medians over rounds; ``render_share`` = frame / sample says what share of a sample the render is.
There is no bar: the figure sizes datasets (docs/limb_vision.md).

Run: ``.venv/bin/python benchmarks/bench_limb_synthesis.py [--quick] [--json PATH]``.
"""

from __future__ import annotations

import statistics
import sys
import time

import common


def run(quick: bool = False) -> dict:
    import mujoco
    import numpy as np

    from biolab.data.limb import LimbSampler, LimbSynthConfig, draw_articulation

    samples, rounds = (2, 2) if quick else (20, 7)
    sampler = LimbSampler(LimbSynthConfig(complex="left_arm", chunk=samples))
    body = sampler.body
    arm = body.model.jnt_qposadr[body.group("left_arm").joints]
    rng = np.random.default_rng(0)
    sampler.chunk(0, 1)                      # compiles the kernels outside the timing
    counter = iter(range(1, 10**6))

    def sample():
        sampler.chunk(next(counter), samples)

    def draw():
        for _ in range(samples):
            draw_articulation(body, "left_arm", rng)

    def frame():
        for i in range(samples):
            body.data.qpos[arm] += 0.002 * (1 if i % 2 else -1)
            mujoco.mj_kinematics(body.model, body.data)
            sampler.render(i)

    parts = {"sample": sample, "draw": draw, "frame": frame}
    times = {n: [] for n in parts}
    for order in common.alternating(parts, rounds):
        for name in order:
            t0 = time.perf_counter()
            parts[name]()
            times[name].append((time.perf_counter() - t0) / samples)
    med = {n: statistics.median(t) for n, t in times.items()}
    return {"samples_per_round": samples, "rounds": rounds, "ms": {n: round(1e3 * v, 2) for n, v in med.items()},
            "samples_per_s": round(1 / med["sample"], 1), "render_share": round(med["frame"] / med["sample"], 3),
            "load_avg": common.load_avg()}


def table(res: dict) -> str:
    rows = ["| part | ms per sample |", "|---|---|"]
    rows += [f"| {n} | {res['ms'][n]:.2f} |" for n in ("sample", "draw", "frame")]
    rows.append(f"\n{res['samples_per_s']:.1f} samples/s; the render is {100 * res['render_share']:.0f}% of a sample")
    return "\n".join(rows)


def summary_rows(res: dict) -> list[str]:
    """Rows of ``run.py``'s summary table (benchmark | measured | bar | result)."""
    return [f"| limb vision synthesis, left arm: samples/s; bridge frame / whole sample | {res['samples_per_s']:.1f}; "
            f"{res['render_share']:.3f} ({res['ms']['frame']:.1f} of {res['ms']['sample']:.1f} ms) | (reference) | — |"]


def heading(res: dict) -> str:
    """Heading of this benchmark's section in ``run.py``'s report (its table is :func:`table`)."""
    return "Limb vision synthesis (left arm, ideal foveation, spp 1)"


def main(argv=None) -> int:
    return common.main(argv, __doc__, lambda a: run(a.quick), table)


if __name__ == "__main__":
    sys.exit(main())
