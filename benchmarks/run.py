"""Run every benchmark, print a Markdown summary and write ``benchmarks/results.json``.

Each benchmark runs in its own fresh process (``--json`` to a temporary file), one after the
other, so none inherits another's compiled kernels or memory. ``make bench`` runs this file;
``--quick`` passes ``--quick`` on (a smoke run of a few seconds each) and writes no file
unless ``--out`` is given.

Usage: ``.venv/bin/python benchmarks/run.py [--quick] [--out PATH]``
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
BENCHMARKS = ("bench_sensor_vs_perspective", "bench_onv_throughput", "bench_optics", "bench_synthesis",
              "bench_training", "bench_inference", "bench_body_step", "bench_bridge", "bench_reaching_env",
              "bench_head_control", "bench_solvers", "bench_cannon", "bench_cannon_variants", "bench_limb_synthesis",
              "bench_motor_inference")


def _machine() -> dict:
    cpu = platform.processor()
    info = Path("/proc/cpuinfo")
    if info.exists():
        cpu = next((ln.split(":", 1)[1].strip() for ln in info.read_text().splitlines()
                    if ln.startswith("model name")), cpu)
    versions = {}
    for mod in ("drjit", "mitsuba", "numpy"):
        try:
            versions[mod] = __import__(mod).__version__
        except Exception:  # pragma: no cover - reporting only
            versions[mod] = None
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                                text=True, check=False).stdout.strip() or None
    except OSError:
        commit = None
    return {"cpu": cpu, "cpus": os.cpu_count(), "python": platform.python_version(),
            "platform": platform.platform(), "commit": commit, **versions}


def summary(results: dict) -> str:
    """The Markdown summary table (one row per bar) followed by each benchmark's own table.

    Each benchmark module provides ``summary_rows(result)``, ``heading(result)`` and
    ``table(result)``; a new benchmark needs only its name in :data:`BENCHMARKS`.
    """
    sys.path.insert(0, str(HERE))
    rows = ["| benchmark | measured | bar | result |", "|---|---|---|---|"]
    sections = []
    for name in BENCHMARKS:
        res = results.get(name)
        if not res:
            continue
        module = importlib.import_module(name)
        rows += module.summary_rows(res)
        sections += ["", f"## {module.heading(res)}", "", module.table(res)]
    return "\n".join(["## Summary", "", *rows, *sections])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smoke run: every benchmark with --quick")
    ap.add_argument("--out", type=Path, default=None,
                    help="where to write the JSON (default benchmarks/results.json; none with --quick)")
    ap.add_argument("--only", nargs="+", choices=BENCHMARKS, help="run only these benchmarks")
    args = ap.parse_args(argv)
    if args.out is None and not args.quick:
        args.out = HERE / "results.json"
    results = {"machine": _machine(), "quick": args.quick,
               "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
               "load_avg_before": [round(x, 2) for x in os.getloadavg()]}
    t_all = time.perf_counter()
    failed = []
    with tempfile.TemporaryDirectory(prefix="biolab-bench-") as tmp:
        for name in args.only or BENCHMARKS:
            out = Path(tmp) / f"{name}.json"
            cmd = [sys.executable, str(HERE / f"{name}.py"), "--json", str(out)]
            cmd += ["--quick"] if args.quick else []
            print(f"$ {' '.join(cmd[1:])}", flush=True)
            t0 = time.perf_counter()
            proc = subprocess.run(cmd, cwd=ROOT, check=False)
            if proc.returncode != 0 or not out.exists():
                failed.append(name)
                print(f"{name} failed (exit {proc.returncode})", file=sys.stderr)
                continue
            results[name] = json.loads(out.read_text())
            results[name]["wall_s"] = round(time.perf_counter() - t0, 1)
    results["total_wall_s"] = round(time.perf_counter() - t_all, 1)
    results["load_avg_after"] = [round(x, 2) for x in os.getloadavg()]
    if args.out is not None:
        args.out.write_text(json.dumps(results, indent=2))
    print()
    print(summary(results))
    print(f"\nmachine: {results['machine']['cpu']}, {results['machine']['cpus']} CPUs; drjit "
          f"{results['machine']['drjit']}, mitsuba {results['machine']['mitsuba']}; load average "
          f"{results['load_avg_before']} -> {results['load_avg_after']}; {results['total_wall_s']} s."
          + (f" Wrote {args.out}" if args.out is not None else ""))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
