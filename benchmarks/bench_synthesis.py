"""Foveation synthesis rate against the retina sensor's ONV rate, side by side; disk and time for 1M pairs.

What is measured
----------------
In one process, interleaved call by call at the same batch B (views) and spp:

- **sensor**: ``RetinaRenderer("foveation", B eyes, spp, frozen=True).render(eyes=…, seed=…)``
  with prebuilt poses — ``bench_onv_throughput``'s timed call, its ``mi.render`` frozen as the
  synthesis's is (:attr:`biolab.render.RetinaRenderer.frozen`), so that the ratio compares the
  pipeline, not the tracing one side skips;
- **synthesis**: :func:`biolab.data.synthesize` extending (resuming) the dataset by chunks of
  B/2 pairs — target sampling, eye poses, the same render, float16 conversion, the zarr write
  (Blosc-lz4, in a writer thread overlapping the next render) and the commits of ``attrs["n"]``.

Blocks of ``--block`` (default 12) sensor calls and as many chunks alternate; ``ratio = sensor
seconds per call / synthesis seconds per chunk`` (medians over blocks; both render B views per
call), the bar is ≥ 0.8. Each synthesis block is one resumed ``synthesize`` call, which pays once
what a long run pays once: opening and checking the dataset (about 14 ms), starting its writer
thread, and its last chunk's write and commit, which no render overlaps. Blocks of 3 chunks (the
benchmark before) charged that to 3 chunks, about 7% of the synthesis's time, a cost a 1M-pair
run, one call, spreads over thousands; 12 keep it near 2% (``--block 3`` measures the old way).
Disk per pair is the dataset folder's size over its pairs after the timed chunks (chunks of
``--chunk`` pairs, default 256, as the CLI writes them); 1M pairs (the paper's size) extrapolate
time from the synthesis rate and disk from bytes per pair, against the free space of the
folder's disk.

Run: ``.venv/bin/python benchmarks/bench_synthesis.py [--quick] [--json PATH]``.
"""

from __future__ import annotations

import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import common

BAR = 0.8
PAPER_PAIRS = 1_000_000
BLOCK = 12         # calls per timed block, and chunks per synthesize call (module docstring)


def _size(path: Path) -> int:
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file())


def measure(batch: int = 256, spp: int = 4, repeats: int = 12, disk_chunks: int = 8, chunk: int = 256,
            block: int = BLOCK) -> dict:
    from bench_onv_throughput import _eye_sets

    from biolab.backend import use_variant
    from biolab.data.foveation import SynthConfig, synthesize
    from biolab.render import RetinaRenderer, load_scene

    use_variant("rgb")
    sets = _eye_sets(batch)
    sensor = RetinaRenderer(load_scene("foveation"), sets[0], spp=spp, frozen=True)
    cfg = SynthConfig(seed=0, spp=spp, batch=batch, chunk=batch // 2)
    pairs = cfg.renderer()
    tmp = Path(tempfile.mkdtemp(prefix="bench_synth_"))
    try:
        sensor.render(eyes=sets[1], seed=0)                          # compile / load both kernels
        synthesize(tmp / "timed", cfg.chunk, cfg, progress=False, renderer=pairs)
        from biolab.data.targets import sample_targets
        import numpy as np

        same = []
        for j in range(2):   # the synthesis's own poses: its spheres are larger than the benchmark's
            t = sample_targets(np.random.default_rng([99, j]), cfg.chunk, cfg.ranges)
            same.append(pairs.poses(t["target"], t["radius"], t["gaze"]))
        sensor_same = RetinaRenderer(pairs.scene, same[0], spp=spp, frozen=True)
        sensor_same.render(eyes=same[1], seed=0)
        t_sensor, t_synth, t_same = [], [], []
        for i in range(repeats):
            t0 = time.perf_counter()
            for j in range(block):
                sensor_same.render(eyes=same[j % 2], seed=i * block + j + 1)
            t_same.append((time.perf_counter() - t0) / block)
            t0 = time.perf_counter()
            for j in range(block):
                sensor.render(eyes=sets[j % 2], seed=i * block + j + 1)
            t_sensor.append((time.perf_counter() - t0) / block)
            t0 = time.perf_counter()                                 # block more chunks: a resume
            synthesize(tmp / "timed", (1 + (i + 1) * block) * cfg.chunk, cfg, progress=False, renderer=pairs)
            t_synth.append((time.perf_counter() - t0) / block)
        # disk with the CLI's chunk size
        dcfg = SynthConfig(seed=0, spp=spp, batch=batch, chunk=chunk)
        synthesize(tmp / "disk", disk_chunks * chunk, dcfg, progress=False, renderer=pairs)
        bytes_per_pair = _size(tmp / "disk") / (disk_chunks * chunk)
        free = shutil.disk_usage(tmp).free
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    s_sensor, s_synth = statistics.median(t_sensor), statistics.median(t_synth)
    s_same = statistics.median(t_same)
    pairs_per_s = cfg.chunk / s_synth
    raw = 2 * pairs.features * 2 + 4 * (4 + 3 + 1 + 4 + 2)
    return {"B": batch, "spp": spp, "repeats": repeats, "block": block, "features": pairs.features,
            "sensor_onvs_per_s": batch / s_sensor, "synthesis_onvs_per_s": batch / s_synth,
            "synthesis_pairs_per_s": pairs_per_s, "ratio": s_sensor / s_synth, "bar": BAR,
            "pass": s_sensor / s_synth >= BAR,
            "sensor_same_views_onvs_per_s": batch / s_same, "ratio_same_views": s_same / s_synth, "bytes_per_pair": bytes_per_pair,
            "raw_bytes_per_pair": raw, "compression": raw / bytes_per_pair,
            "paper_pairs": PAPER_PAIRS, "paper_hours": PAPER_PAIRS / pairs_per_s / 3600,
            "paper_gb": bytes_per_pair * PAPER_PAIRS / 1e9, "free_gb": free / 1e9,
            "paper_fits": bytes_per_pair * PAPER_PAIRS < free}


def table(r: dict) -> str:
    return "\n".join([
        "| B | spp | sensor ONVs/s (benchmark poses; synthesis poses) | synthesis ONVs/s (pairs/s) | ratio (same poses) "
        "| bytes/pair (compression) | 1M pairs: time, disk (free) |",
        "|---|---|---|---|---|---|---|",
        f"| {r['B']} | {r['spp']} | {r['sensor_onvs_per_s']:,.0f}; {r['sensor_same_views_onvs_per_s']:,.0f} | "
        f"{r['synthesis_onvs_per_s']:,.0f} ({r['synthesis_pairs_per_s']:,.0f}) | **{r['ratio']:.3f}** "
        f"({r['ratio_same_views']:.3f}) (bar ≥ {r['bar']}) | "
        f"{r['bytes_per_pair']:,.0f} ({r['compression']:.1f}×) | {r['paper_hours']:.2f} h, "
        f"{r['paper_gb']:.2f} GB ({r['free_gb']:.0f} GB free) |"])


def summary_rows(res: dict) -> list[str]:
    """Rows of ``run.py``'s summary table (benchmark | measured | bar | result)."""
    return [f"| synthesis / sensor ONV rate, B={res['B']} spp={res['spp']} | {res['ratio']:.3f} "
            f"(same poses {res['ratio_same_views']:.3f}) | >= {res['bar']} | {common.verdict(res['pass'])} |"]


def heading(res: dict) -> str:
    """Heading of this benchmark's section in ``run.py``'s report (its table is :func:`table`)."""
    return "Foveation synthesis (biolab synth foveation)"


def _options(ap) -> None:
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--spp", type=int, default=4)
    ap.add_argument("--block", type=int, default=None, help=f"calls per timed block (default {BLOCK}; 2 with --quick)")


def main(argv=None) -> int:
    return common.main(
        argv, __doc__, lambda a: measure(a.batch, a.spp, repeats=3 if a.quick else 8,
                                         disk_chunks=2 if a.quick else 8, chunk=a.batch // 2 if a.quick else 256,
                                         block=a.block or (2 if a.quick else BLOCK)),
        table, quick_help="a few calls only (smoke run)", options=_options)


if __name__ == "__main__":
    sys.exit(main())
