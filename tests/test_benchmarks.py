"""The benchmark scripts still run (their --quick smoke mode; its numbers mean nothing), and their shared helpers work."""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_benchmarks_quick_run():
    done = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "run.py"), "--quick"],
                          cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "ONVs/s" in done.stdout and "perspective" in done.stdout and "body bridge" in done.stdout


def test_common_main_and_alternating(tmp_path, capsys):
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import common
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))
    assert [list(o) for o in common.alternating({"a": 1, "b": 2, "c": 3}, 3)] == [
        ["a", "b", "c"], ["c", "b", "a"], ["a", "b", "c"]]
    out = tmp_path / "r.json"
    rc = common.main(["--quick", "--n", "3", "--json", str(out)], "Doc line.\nmore",
                     lambda a: {"n": a.n, "quick": a.quick}, lambda r: f"table {r['n']}",
                     options=lambda ap: ap.add_argument("--n", type=int),
                     headline=lambda r: "head", footer=lambda r: "foot")
    assert rc == 0 and capsys.readouterr().out == "head\ntable 3\nfoot\n"
    assert json.loads(out.read_text()) == {"n": 3, "quick": True}
    # measure returning None (a child process's own report): nothing more printed or written
    out.unlink()
    assert common.main(["--json", str(out)], "Doc.", lambda a: None, lambda r: "never") == 0
    assert capsys.readouterr().out == "" and not out.exists()


def test_cannon_commits_unpacks_a_base_and_refuses_what_it_cannot_compare(tmp_path):
    """bench_cannon_commits.py's base: a commit unpacked with the loop it runs; a name that is no
    commit, or a commit from before ``loop_with_20_networks``, is refused in one line; outside a
    git checkout (an sdist or a copy: no commits to compare) so is everything."""
    import pytest

    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import bench_cannon_commits as bcc
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))
    if not bcc.is_checkout():
        with pytest.raises(SystemExit, match="not a git checkout"):
            bcc.unpack("HEAD", tmp_path)
        return
    full = bcc.unpack("HEAD", tmp_path)
    assert len(full) == 40 and (tmp_path / "tree" / "biolab" / "cannon" / "loop.py").exists()
    with pytest.raises(SystemExit, match="is not a commit"):
        bcc.unpack("no-such-commit-anywhere", tmp_path / "a")
    first = bcc._git("rev-list", "--max-parents=0", "HEAD").stdout.split()[0]
    (tmp_path / "b").mkdir()
    with pytest.raises(SystemExit, match="loop_with_20_networks"):
        bcc.unpack(first, tmp_path / "b")
