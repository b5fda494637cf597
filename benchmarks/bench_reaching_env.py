"""Cost of a ``biolab/Reaching-v0`` step with both retinas' ONVs against the same step without them.

What is measured
----------------
Wall seconds per environment step (the left arm's 63 muscle controls drawn at random, held for
``frame_skip`` = 10 physics steps of 2 ms, then the observation) of

- ``physics``: ``ReachingEnv(onv=False, discrepancy=True)``: the physics and proprioception only;
- ``onv``: ``ReachingEnv()`` (the default): the same plus the bridge's pose sync and both retinas
  rendered from the live body scene at spp 1.

Both run in this process, interleaved in rounds of ``STEPS`` steps (episodes reset when
truncated); medians over rounds are compared as a ratio (2 shared cores: ratios are steadier
than times). ``realtime`` is simulated seconds per wall second. There is no bar: the figure says
what an RL agent pays for vision in this environment.

Run: ``.venv/bin/python benchmarks/bench_reaching_env.py [--quick] [--json PATH]``.
"""

from __future__ import annotations

import statistics
import sys
import time

import common


def _round(env, steps: int, rng) -> float:
    start = time.perf_counter()
    for _ in range(steps):
        *_, truncated, _ = env.step(rng.uniform(0, 1, env.action_space.shape).astype("float32"))
        if truncated:
            env.reset()
    return (time.perf_counter() - start) / steps


def run(quick: bool = False) -> dict:
    import numpy as np

    from biolab.envs import ReachingEnv

    steps, rounds = (5, 2) if quick else (25, 7)
    envs = {"physics": ReachingEnv(onv=False, discrepancy=True), "onv": ReachingEnv()}
    for env in envs.values():
        env.reset(seed=0)
        _round(env, 2, np.random.default_rng(0))  # compiles the render kernels outside the timing
    rng = np.random.default_rng(1)
    times = {name: [] for name in envs}
    for order in common.alternating(envs, rounds):
        for name in order:
            times[name].append(_round(envs[name], steps, rng))
    med = {name: statistics.median(t) for name, t in times.items()}
    simulated = envs["onv"].frame_skip * envs["onv"].body.model.opt.timestep
    return {"steps_per_round": steps, "rounds": rounds, "simulated_s_per_step": simulated,
            "ms_per_step": {n: round(1e3 * v, 2) for n, v in med.items()},
            "ratio_onv_to_physics": round(med["onv"] / med["physics"], 3),
            "realtime": {n: round(simulated / v, 3) for n, v in med.items()},
            "load_avg": common.load_avg()}


def table(res: dict) -> str:
    rows = ["| observation | ms per step (20 ms simulated) | real-time factor |", "|---|---|---|"]
    for n in ("physics", "onv"):
        rows.append(f"| {n} | {res['ms_per_step'][n]:.2f} | {res['realtime'][n]:.2f} |")
    rows.append(f"\nratio onv / physics: {res['ratio_onv_to_physics']:.3f}")
    return "\n".join(rows)


def summary_rows(res: dict) -> list[str]:
    """Rows of ``run.py``'s summary table (benchmark | measured | bar | result)."""
    return [f"| Reaching-v0 step with both retinas' ONVs / without | {res['ratio_onv_to_physics']:.3f} "
            f"({res['ms_per_step']['onv']:.1f} vs {res['ms_per_step']['physics']:.1f} ms) | (reference) | — |"]


def heading(res: dict) -> str:
    """Heading of this benchmark's section in ``run.py``'s report (its table is :func:`table`)."""
    return "Gymnasium reaching step (10 physics steps, with and without ONVs)"


def main(argv=None) -> int:
    return common.main(argv, __doc__, lambda a: run(a.quick), table)


if __name__ == "__main__":
    sys.exit(main())
