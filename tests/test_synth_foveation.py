"""The foveation training set: labels, the one-kernel placement, determinism, kill/resume, Ray."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from biolab.data import SynthConfig, TargetRanges, angular_error_deg, sample_targets, synthesize
from biolab.data.store import ARRAYS, open_dataset
from biolab.errors import BiolabError
from conftest import run_biolab

SMALL = {"rings": 12, "angles": 24}          # 288 photoreceptors: fast kernels, same code path


def tiny(**kw) -> SynthConfig:
    return SynthConfig(**{"seed": 3, "spp": 1, "batch": 8, "chunk": 8, "layout_params": SMALL, **kw})


def _arrays(path) -> dict:
    g = open_dataset(path)
    n = g.attrs["n"]
    return {k: g[k][:n] for k in ARRAYS}


def assert_same(a: dict, b: dict):
    for k in ARRAYS:
        assert a[k].shape == b[k].shape, k
        assert a[k].tobytes() == b[k].tobytes(), f"{k} differs"


def test_labels_foveate_against_the_eye():
    """Turning by the label aims each eye at the sphere's centre (oracle: biolab.eye.Eye.angles_to)."""
    from biolab.eye import Binocular

    s = sample_targets(np.random.default_rng(0), 200)
    assert np.allclose(angular_error_deg(s["target"], s["gaze"]), s["eccentricity"], atol=1e-6)
    assert np.abs(s["gaze"][..., 1]).max() <= TargetRanges().max_gaze_phi_deg
    left, right = Binocular()
    for i in range(0, 200, 17):
        for e, eye in enumerate((left, right)):
            th, ph = eye.angles_to(s["target"][i])
            dth, dph = s["label"][i, e]
            assert (s["gaze"][i, e, 0] + dth - th + 180) % 360 - 180 == pytest.approx(0, abs=1e-9)
            assert s["gaze"][i, e, 1] + dph == pytest.approx(ph, abs=1e-9)
    after = s["gaze"] + s["label"]
    assert angular_error_deg(s["target"], after).max() < 1e-6
    # the initial gaze is not the primary one: labels are not the targets' own angles
    assert np.abs(s["gaze"]).mean() > 5


def test_eccentricity_covers_the_field():
    ecc = sample_targets(np.random.default_rng(1), 20000)["eccentricity"]
    frac = lambda lo, hi: float(((ecc >= lo) & (ecc < hi)).mean())
    assert ecc.max() < 80.0
    assert 0.36 < frac(0, 5) < 0.43          # power 3: P(psi < 5) = (5/80)^(1/3) = 0.397
    assert frac(45, 60) > 0.08 and frac(60, 80) > 0.08


def test_placement_equals_moving_the_sphere(rgb):
    """Similarity-placed eyes see what eyes at the true pose see with the sphere really moved there.

    Under a constant environment only (no point light, whose direction the placement keeps
    instead) both renders must agree photoreceptor by photoreceptor.
    """
    from biolab.data import PairRenderer
    from biolab.eye import Binocular
    from biolab.render import RetinaRenderer, SceneObjects, load_scene

    def scene():
        return load_scene({"type": "scene", "integrator": {"type": "direct", "hide_emitters": True},
                           "target": {"type": "sphere", "center": [0.3, -0.2, 1.5], "radius": 0.07,
                                      "bsdf": {"type": "diffuse"}},
                           "env": {"type": "constant", "radiance": {"type": "rgb", "value": 0.5}}})

    s = sample_targets(np.random.default_rng(5), 4, TargetRanges(ecc_max_deg=40))
    pr = PairRenderer(batch=2, spp=2, layout_params=SMALL, scene=scene())
    direct_scene = scene()
    objects = SceneObjects(direct_scene)
    left, right = Binocular(layout_params=SMALL)
    direct = RetinaRenderer(direct_scene, [left, right], spp=2)
    for i in range(4):
        ours = pr.render(s["target"][i:i + 1], s["radius"][i:i + 1], s["gaze"][i:i + 1], [11])[0]
        objects.move("target", position=s["target"][i], radius=s["radius"][i])
        eyes = [left.rotated(*s["gaze"][i, 0]), right.rotated(*s["gaze"][i, 1])]
        theirs = direct.render(eyes=eyes, seed=11).onv
        assert (ours > 0).sum() > 3, "the sphere must be visible"
        hit_ours, hit_theirs = ours > 0, theirs > 0
        assert (hit_ours != hit_theirs).sum() <= 3                       # rays grazing the rim
        both = hit_ours & hit_theirs
        assert np.allclose(ours[both], theirs[both], rtol=1e-3)


def test_the_paper_retina_sees_every_target_within_50_degrees(rgb):
    from biolab.data import PairRenderer

    s = sample_targets(np.random.default_rng(2), 64)
    onv = PairRenderer(batch=128, spp=1).render(s["target"], s["radius"], s["gaze"], [0])
    seen = (onv > 0).any(axis=2)
    assert seen[s["eccentricity"] < 50].all()


def test_same_seed_same_dataset(tmp_path, rgb):
    a, b, c = (synthesize(tmp_path / x, 20, cfg, progress=False)
               for x, cfg in (("a", tiny()), ("b", tiny()), ("c", tiny(seed=4))))
    da, db, dc = _arrays(a), _arrays(b), _arrays(c)
    assert_same(da, db)
    assert not np.array_equal(da["onv"], dc["onv"])
    assert da["onv"].dtype == np.float16 and da["onv"].shape == (20, 2, 3 * 288)
    assert (da["onv"] > 0).any(axis=2).mean() > 0.5       # (a 288-photoreceptor retina misses some)
    g = open_dataset(a)
    for key in ("format", "n", "chunk", "features", "eyes", "layout", "layout_params", "seeds", "scene",
                "variant", "spp", "label_definition", "label_units", "code_version", "ranges"):
        assert key in g.attrs, key
    assert g.attrs["n"] == 20 and g.attrs["label_units"] == "deg" and g.attrs["eyes"] == ["left", "right"]
    assert g["onv"].chunks[0] == g.attrs["chunk"] == 8
    # a short last chunk holds the first rows of the full chunk: extending keeps every row
    synthesize(a, 32, tiny(), progress=False)
    longer = _arrays(a)
    assert_same({k: v[:20] for k, v in longer.items()}, da)
    assert_same(longer, _arrays(synthesize(tmp_path / "d", 32, tiny(), progress=False)))


def test_resume_refuses_another_configuration(tmp_path, rgb):
    synthesize(tmp_path / "a", 8, tiny(), progress=False)
    with pytest.raises(BiolabError, match="spp"):
        synthesize(tmp_path / "a", 16, tiny(spp=2), progress=False)
    (tmp_path / "f").mkdir()
    (tmp_path / "f" / "x.txt").write_text("not a dataset")
    with pytest.raises(BiolabError, match="not a zarr dataset|not a biolab.foveation"):
        synthesize(tmp_path / "f", 8, tiny(), progress=False)
    with pytest.raises(BiolabError, match="multiple of batch"):
        tiny(chunk=6)


def _cli(out, n, *extra):
    return [sys.executable, "-m", "biolab", "synth", "foveation", "--n", str(n), "-o", str(out), "--seed", "3",
            "--spp", "1", "--batch", "8", "--chunk", "8", "--param", "rings=12", "--param", "angles=24", *extra]


def _kill_midway(out, n, sig):
    """Start a real run, wait until some chunks are complete, send ``sig``; return (proc, n at kill)."""
    # stderr to a file: a pipe nobody reads fills with tqdm's updates and stalls the child
    log = open(out.parent / f"{out.name}.stderr", "w")
    proc = subprocess.Popen(_cli(out, n), stdout=subprocess.DEVNULL, stderr=log, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})
    deadline = time.time() + 120
    done = 0
    while time.time() < deadline and proc.poll() is None:
        try:
            done = open_dataset(out).attrs["n"]
        except (BiolabError, KeyError, FileNotFoundError):
            done = 0
        if done >= 24:
            break
        time.sleep(0.01)
    proc.send_signal(sig)
    proc.wait(timeout=60)
    log.close()
    return proc, open_dataset(out).attrs["n"]


KILL_N = 600


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory, rgb_module):
    return _arrays(synthesize(tmp_path_factory.mktemp("ref") / "ref", KILL_N, tiny(), progress=False))


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT])
def test_killed_run_resumes_to_the_uninterrupted_dataset(tmp_path, uninterrupted, sig):
    n, reference = KILL_N, uninterrupted
    proc, at_kill = _kill_midway(tmp_path / "run", n, sig)
    assert 24 <= at_kill < n, f"the kill must land mid-way (n={at_kill} of {n})"
    if sig == signal.SIGINT:
        err = (tmp_path / "run.stderr").read_text()
        assert proc.returncode == 130 and "run the same command to resume" in err, err[-2000:]
    # what the killed run declares complete is complete and correct: nothing half-written
    partial = _arrays(tmp_path / "run")
    assert_same(partial, {k: v[:at_kill] for k, v in reference.items()})
    done = subprocess.run(_cli(tmp_path / "run", n), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert_same(_arrays(tmp_path / "run"), reference)


@pytest.mark.slow
def test_ray_two_workers_equals_single_process(tmp_path, rgb):
    import ray

    single = _arrays(synthesize(tmp_path / "single", 28, tiny(), progress=False))
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False,
             runtime_env={"env_vars": {"PYTHONPATH": os.pathsep.join(sys.path)}})
    try:
        out = synthesize(tmp_path / "ray", 28, tiny(), ray_address="local", workers=2, progress=False)
    finally:
        ray.shutdown()
    assert_same(_arrays(out), single)


def test_cli_bad_input_is_one_line(tmp_path):
    r = subprocess.run(_cli(tmp_path / "x", 10) + ["--batch", "7"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert r.stderr.startswith("biolab: error:") and len(r.stderr.strip().splitlines()) == 1


def test_merge_puts_datasets_one_after_another(tmp_path, rgb):
    """``biolab synth merge``: the rows of each source in order (a DAgger aggregate), every source
    listed, datasets of other sizes and a used folder refused in one line."""
    import zarr

    from biolab.data import store

    a = synthesize(tmp_path / "a", 20, tiny(seed=1), progress=False)
    b = synthesize(tmp_path / "b", 13, tiny(seed=2, chunk=4), progress=False)
    done = run_biolab("synth", "merge", str(a), str(b), "-o", str(tmp_path / "ab"))
    assert done.returncode == 0, done.stderr
    merged, ga, gb = (zarr.open_group(str(p), mode="r") for p in (tmp_path / "ab", a, b))
    assert merged.attrs["n"] == 33 and merged.attrs["chunk"] == 8
    assert [s["n"] for s in merged.attrs["sources"]] == [20, 13]
    for name in ARRAYS:
        np.testing.assert_array_equal(merged[name][:], np.concatenate([ga[name][:20], gb[name][:13]]))
    c = synthesize(tmp_path / "c", 8, tiny(layout_params={"rings": 10, "angles": 24}), progress=False)
    with pytest.raises(BiolabError, match="only datasets of the same complex and sizes merge"):
        store.merge([a, c], tmp_path / "ac", store.FOVEATION, progress=False)
    with pytest.raises(BiolabError, match="is not empty"):
        store.merge([a, b], tmp_path / "ab", store.FOVEATION, progress=False)
