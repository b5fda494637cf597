"""The ``biolab`` command line, run as a user runs it: ``python -m biolab …`` in a subprocess.

Oracles: the public API in this process (``make_layout``, ``Eye.to_world``) for what the files
must hold, the npz contract of :meth:`biolab.OpticNerve.save`, and the CLI's error contract
(exit status 2, exactly one stderr line ``biolab: error: …``, no traceback).
"""

from __future__ import annotations

import csv

import numpy as np
import pytest

import biolab
from biolab.eye import rotation
from conftest import assert_one_line_error, run_biolab

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _ok(proc):
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    return proc


def test_layout_csv_and_png(tmp_path):
    (tmp_path / "tmp").mkdir()
    _ok(run_biolab("layout", "noisy_log_polar", "--seed", "3", "-o", "tmp/x.csv", cwd=tmp_path))
    out = tmp_path / "tmp" / "x.csv"
    with open(out, newline="") as fh:
        rows = list(csv.DictReader(fh))
    xy = np.array([[float(r["x_mm"]), float(r["y_mm"])] for r in rows])
    expected = biolab.make_layout("noisy_log_polar", seed=3, eye="left").xy
    assert xy.shape == (3600, 2)
    np.testing.assert_allclose(xy, expected, atol=1e-6)
    assert (tmp_path / "tmp" / "x.png").read_bytes()[:8] == PNG_MAGIC


def test_layout_npy_with_count(tmp_path):
    _ok(run_biolab("layout", "uniform", "--n", "400", "-o", "x.npy", cwd=tmp_path))
    xy = np.load(tmp_path / "x.npy")
    assert xy.shape == (400, 2)
    np.testing.assert_allclose(xy, biolab.make_layout("uniform", n=400).xy)
    assert (tmp_path / "x.png").read_bytes()[:8] == PNG_MAGIC


@pytest.fixture(scope="module")
def rgb_npz(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("onv")
    proc = _ok(run_biolab("onv", "foveation", "-o", "out.npz", "--png", "out.png", "--spp", "4", cwd=tmp))
    assert "out.npz" in proc.stdout
    return tmp, np.load(tmp / "out.npz")


def test_onv_npz_contract(rgb_npz):
    tmp, z = rgb_npz
    assert z["onv"].shape == (10800,)
    assert z["origins"].shape == (3600, 3) and z["directions"].shape == (3600, 3)
    assert z["retina_xy"].shape == (3600, 2)
    assert z["to_world"].shape == (4, 4)
    assert str(z["layout"]) == "noisy_log_polar"
    assert str(z["eye"]) == "left" and str(z["mode"]) == "rgb"
    assert "classes" not in z.files
    # retina_xy is in mm: the left retina of seed 0, whose outer ring is ~17.5 mm out.
    np.testing.assert_allclose(z["retina_xy"], biolab.make_layout("noisy_log_polar", seed=0, eye="left").xy)
    # Default pose: the left eye 31.5 mm to the left, looking ahead.
    expected = np.eye(4)
    expected[0, 3] = 0.0315
    np.testing.assert_allclose(z["to_world"], expected, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(z["origins"] - expected[:3, 3], axis=1), 0.012, rtol=1e-5)
    np.testing.assert_allclose(np.linalg.norm(z["directions"], axis=1), 1, atol=1e-6)
    # The foveation scene's sphere is in view and its background black.
    assert 0 < (z["onv"][:3600] > 0).sum() < 3600
    assert (tmp / "out.png").read_bytes()[:8] == PNG_MAGIC


def test_onv_spectral_with_gaze(tmp_path, rgb_npz):
    _ok(run_biolab("onv", "foveation", "--variant", "spectral", "--gaze", "10,5", "--spp", "2",
                   "-o", "s.npz", cwd=tmp_path))
    z = np.load(tmp_path / "s.npz")
    assert z["onv"].shape == (3600,)
    assert z["classes"].shape == (3600,)
    assert set(np.unique(z["classes"])) <= {0, 1, 2, 3}
    assert str(z["mode"]) == "spectral" and "spectral" in str(z["variant"])
    # --gaze THETA,PHI turns the eye: to_world = T(position) · R_y(θ) R_x(-φ).
    np.testing.assert_allclose(z["to_world"][:3, :3], rotation(10, 5), atol=1e-12)
    np.testing.assert_allclose(z["to_world"][:3, 3], (0.0315, 0, 0))
    np.testing.assert_allclose(z["to_world"], biolab.Eye(position=(0.0315, 0, 0), theta=10, phi=5).to_world())
    # ... and the rays turn with it (the same retina as the default pose's).
    _, rgb = rgb_npz
    np.testing.assert_allclose(z["directions"], rgb["directions"] @ rotation(10, 5).T, atol=1e-6)


def test_output_without_suffix_reports_the_file_written(tmp_path):
    proc = _ok(run_biolab("onv", "foveation", "--layout", "uniform", "--param", "n=50", "--spp", "1",
                          "-o", "plain", cwd=tmp_path))
    # numpy appends .npz; the message names the file that exists.
    assert (tmp_path / "plain.npz").is_file()
    assert "plain.npz" in proc.stdout
    assert np.load(tmp_path / "plain.npz")["onv"].shape == (150,)


BAD_XML = '<scene version="3.0.0"><shape type="sphere"></scene>\n'


@pytest.mark.parametrize("args,needles", [
    (["onv", "no/such/scene.xml", "-o", "a.npz"], ["no scene file", "scene.xml"]),
    (["onv", "bad.xml", "-o", "a.npz"], ["cannot load", "bad.xml"]),
    (["onv", "foveation", "--layout", "nope", "-o", "a.npz"], ["unknown layout 'nope'", "noisy_log_polar"]),
    (["onv", "foveation", "--gaze", "200,0", "-o", "a.npz"], ["theta=200", "[-180, 180]"]),
    (["onv", "foveation", "--position", "1,2", "-o", "a.npz"], ["--position", "3"]),
    (["layout", "uniform", "--param", "rings=3", "-o", "x.csv"], ["has no parameter 'rings'", "fov_deg"]),
    (["onv", "foveation", "--spp", "1", "-o", "missing/dir/a.npz"], ["missing/dir/a.npz"]),
], ids=["missing-scene", "malformed-xml", "unknown-layout", "gaze-out-of-range", "short-position",
        "unknown-param", "unwritable-output"])
def test_bad_input_is_one_line_exit_2(tmp_path, args, needles):
    (tmp_path / "bad.xml").write_text(BAD_XML)
    proc = run_biolab(*args, cwd=tmp_path)
    assert_one_line_error(proc, *needles)
    assert not list(tmp_path.glob("*.npz")) and not list(tmp_path.glob("*.csv"))


def test_demo_writes_the_main_jobs_files(tmp_path):
    # The README's first command (at spp 1, the cannon with one ball and networks of the tiny
    # recipe, made into a fresh cache): every file it promises, the npz contract, and pictures
    # that are real images; the second run reuses the cached networks.
    import json
    import os

    out = tmp_path / "out"
    env = {**os.environ, "BIOLAB_CACHE": str(tmp_path / "cache")}
    args = ("demo", "-o", out, "--spp", "1", "--balls", "1", "--scale", "tiny")
    proc = run_biolab(*args, env=env, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    cached = sorted((tmp_path / "cache").glob("cannon-*/*/model.pt"))
    assert len(cached) == 2
    stamp = [p.stat().st_mtime_ns for p in cached]
    summary = json.loads((out / "cannon" / "metrics.json").read_text())
    assert summary["shots"] == 1 and (out / "cannon" / "cannon.gif").stat().st_size > 1000
    names = {p.name for p in out.iterdir()}
    from biolab.resources import scenes_dir

    scenes = {p.stem for p in scenes_dir().glob("*.xml")}
    expected = {"retinas.png", "body.png"} | {f"{s}.png" for s in scenes} | {
        f"{s}_{e}.npz" for s in scenes for e in ("left", "right")}
    assert expected <= names, expected - names
    with np.load(out / "foveation_left.npz") as z:
        assert z["onv"].shape == (10_800,) and z["origins"].shape == (3_600, 3) and str(z["eye"]) == "left"
    from PIL import Image

    body = np.asarray(Image.open(out / "body.png"))
    assert body.shape[1] > 1000 and body.std() > 10   # a picture, not a blank canvas
    proc = run_biolab(*args, env=env, timeout=300)          # resumes: the one shot is done
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert [p.stat().st_mtime_ns for p in cached] == stamp
