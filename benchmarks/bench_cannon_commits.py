"""The cannon loop with all 20 networks at two commits, process by process alternating: what a change of the code does to the loop's speed, and whether it fires the same shots.

What is measured
----------------
The loop of ``bench_cannon.py`` (:func:`bench_cannon.loop_with_20_networks`: the shipped motor
DNNs, 10 untrained vision DNNs of the loop's shapes in their int8 stacks, perfect eyes steering)
at this checkout (or at ``--head REV``) and at ``--base REV``, commits of this repository
unpacked (``git archive``) into a temporary folder. A change of the code cannot run beside its previous version in one
process, so each side runs in a fresh process of its own, the two alternating round by round and
the order swapping every round (the head first, then the base first, ...), so that the
host's drift (a third from one sitting to the next) falls on both. Each process fires shot 0
untimed (kernels, the stacks' first products), then shots 1 to ``--shots``.

Reported: each round's real-time factor (simulated over wall time) of both sides and their
ratio, the median ratio, the mean stages of both (wall s per simulated s,
:data:`biolab.cannon.loop.STAGES`), and whether both fired the same shots to the bit: a digest
of every shot's result and frame log (all but its wall times). A change meant only to be faster
should leave the digests equal; where they differ, the two sides did not run the same shots and
the ratio mixes speed with behaviour.

The base needs ``benchmarks/bench_cannon.py`` with ``loop_with_20_networks`` (commit abc4d88
and later).

Run: ``.venv/bin/python benchmarks/bench_cannon_commits.py --base REV [--head REV] [--rounds R] [--shots N] [--quick] [--json PATH]``.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

import common

ROUNDS = 3
SHOTS = 6

#: What each side's process runs, in that side's tree (its ``benchmarks/`` and root on the path).
CHILD = """
import dataclasses, hashlib, json, sys
import bench_cannon
from biolab.cannon.loop import STAGES
loop = bench_cannon.loop_with_20_networks()
loop.shoot(0)
results = [loop.shoot(k) for k in range(1, {shots} + 1)]
sim = sum(r.sim_time for r in results)
digest = hashlib.sha256()
for r in results:
    fields = dataclasses.asdict(r)
    fields.pop("wall_time"), fields.pop("stages")
    digest.update(repr(sorted(fields.items())).encode())
print(json.dumps({{"realtime": sim / sum(r.wall_time for r in results),
                  "stages": {{k: sum(r.stages[k] for r in results) / sim for k in STAGES}},
                  "intercepted": sum(r.intercepted for r in results), "digest": digest.hexdigest()}}))
"""


def _git(*args, text=True):
    try:
        return subprocess.run(["git", "-C", str(common.ROOT), *args], capture_output=True, check=False, text=text)
    except FileNotFoundError:
        raise SystemExit("bench_cannon_commits: git is not installed; it compares commits of a git checkout") from None


def is_checkout() -> bool:
    """Whether the repository root is a git checkout (an sdist or a copied tree has no commits)."""
    return _git("rev-parse", "--is-inside-work-tree").returncode == 0


def _require_checkout() -> None:
    if not is_checkout():
        raise SystemExit(f"bench_cannon_commits: {common.ROOT} is not a git checkout (an sdist or a copy): "
                         "there are no commits to compare; run it in a clone of the repository")


def unpack(rev: str, into: Path) -> str:
    """Unpack commit ``rev`` of this repository into ``into / "tree"`` (``into`` exists); returns
    its full hash."""
    _require_checkout()
    found = _git("rev-parse", "--verify", "--quiet", f"{rev}^{{commit}}")
    if found.returncode:
        raise SystemExit(f"bench_cannon_commits: {rev!r} is not a commit of {common.ROOT}; give a hash, tag or branch")
    full = found.stdout.strip()
    archive = _git("archive", "--format=tar", full, text=False)
    if archive.returncode:
        raise SystemExit(f"bench_cannon_commits: git archive {full[:10]} failed: {archive.stderr.decode().strip()}")
    tar = into / "base.tar"
    tar.write_bytes(archive.stdout)
    with tarfile.open(tar) as t:
        t.extractall(into / "tree", filter="data")
    bench = into / "tree" / "benchmarks" / "bench_cannon.py"
    if not bench.exists() or "def loop_with_20_networks" not in bench.read_text(errors="replace"):
        raise SystemExit(f"bench_cannon_commits: commit {full[:10]} has no benchmarks/bench_cannon.py with "
                         "loop_with_20_networks (abc4d88 and later have it); pick a later base")
    return full


def side(tree: Path, shots: int) -> dict:
    """One process of one side: the child's JSON line."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tree / "benchmarks"), str(tree)])}
    out = subprocess.run([sys.executable, "-c", CHILD.format(shots=shots)], cwd=tree, env=env,
                         capture_output=True, text=True)
    if out.returncode:
        tail = (out.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise SystemExit(f"bench_cannon_commits: the loop at {tree} failed: {tail}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def run(base: str, rounds: int, shots: int, head: str | None = None) -> dict:
    """Both sides' rounds: ``base`` against ``head`` (a commit; None: this checkout, as it is)."""
    _require_checkout()
    with tempfile.TemporaryDirectory(prefix="bench_cannon_commits_") as tmp:
        sides = {"head": head, "base": base}
        trees, commits = {}, {}
        for name, rev in sides.items():
            if rev is None:
                trees[name] = common.ROOT
                edited = bool(_git("status", "--porcelain", "--untracked-files=no").stdout.strip())
                commits[name] = _git("rev-parse", "HEAD").stdout.strip() + (" with uncommitted edits" if edited else "")
            else:
                (Path(tmp) / name).mkdir()
                commits[name] = unpack(rev, Path(tmp) / name)
                trees[name] = Path(tmp) / name / "tree"
        runs = {name: [] for name in trees}
        order = list(trees)
        for k in range(rounds):
            for name in (order if k % 2 == 0 else order[::-1]):
                runs[name].append(side(trees[name], shots))
    ratios = [a["realtime"] / b["realtime"] for a, b in zip(runs["head"], runs["base"])]
    stages = {name: {s: round(statistics.fmean(r["stages"][s] for r in rs), 4) for s in rs[0]["stages"]}
              for name, rs in runs.items()}
    digests = {r["digest"] for rs in runs.values() for r in rs}
    return {"base": commits["base"], "head": commits["head"], "rounds": rounds, "shots": shots,
            "realtime": {name: [round(r["realtime"], 3) for r in rs] for name, rs in runs.items()},
            "ratios": [round(x, 3) for x in ratios], "median_ratio": round(statistics.median(ratios), 3),
            "stages": stages, "intercepted": {name: [r["intercepted"] for r in rs] for name, rs in runs.items()},
            "same_shots": len(digests) == 1, "load_avg": common.load_avg()}


def table(res: dict) -> str:
    rows = ["| round | head | base | ratio |", "|---|---|---|---|"]
    for k, (a, b, x) in enumerate(zip(res["realtime"]["head"], res["realtime"]["base"], res["ratios"])):
        rows.append(f"| {k + 1}{' (base first)' if k % 2 else ''} | {a:.3f} | {b:.3f} | {x:.3f} |")
    rows.append(f"| **median** | | | **{res['median_ratio']:.3f}** |")
    rows += ["", "| stage (wall s per simulated s, mean) | head | base | difference |", "|---|---|---|---|"]
    here, base = res["stages"]["head"], res["stages"]["base"]
    for s in here:
        rows.append(f"| {s} | {here[s]:.3f} | {base.get(s, float('nan')):.3f} | {here[s] - base.get(s, float('nan')):+.3f} |")
    return "\n".join(rows)


def headline(res: dict) -> str:
    same = "the same shots to the bit" if res["same_shots"] else "NOT the same shots (behaviour changed too)"
    head = res["head"][:10] + res["head"][40:]
    return (f"cannon loop, 20 DNNs: head ({head}) / base ({res['base'][:10]}), "
            f"{res['rounds']} rounds of {res['shots']} shots: median ratio {res['median_ratio']:.3f}; {same}")


def main(argv=None) -> int:
    def options(ap):
        ap.add_argument("--base", required=True, help="the commit to compare against (hash, tag or branch)")
        ap.add_argument("--head", default=None, help="the commit to measure (default: this checkout as it is, edits included)")
        ap.add_argument("--rounds", type=int, default=None, help=f"rounds, each side once a round (default {ROUNDS})")
        ap.add_argument("--shots", type=int, default=None, help=f"shots timed per process (default {SHOTS})")

    def measure(a):
        rounds = (1 if a.quick else ROUNDS) if a.rounds is None else a.rounds
        shots = (1 if a.quick else SHOTS) if a.shots is None else a.shots
        if rounds < 1 or shots < 1:
            raise SystemExit("bench_cannon_commits: --rounds and --shots must be at least 1")
        return run(a.base, rounds, shots, a.head)

    return common.main(argv, __doc__, measure, table, headline=headline, options=options,
                       quick_help="one round of one shot")


if __name__ == "__main__":
    sys.exit(main())
