"""The limb vision DNNs: data (determinism, resume after SIGKILL, labels against MuJoCo), training, evaluation."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import mujoco
import numpy as np
import pytest
import torch

from biolab.cli import main
from biolab.data.limb import LAYOUT, LimbSampler, LimbSynthConfig, synthesize_limb
from biolab.data.store import open_dataset
from biolab.errors import BiolabError

N, CHUNK = 24, 4
CFG = LimbSynthConfig(complex="left_arm", seed=3, chunk=CHUNK)


def _arrays(path) -> dict:
    g = open_dataset(path, layout=LAYOUT)
    n = int(g.attrs["n"])
    return {k: np.asarray(g[k][:n]) for k in LAYOUT.arrays}


@pytest.fixture(scope="module")
def sampler(rgb_module):
    return LimbSampler(CFG)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory, sampler):
    return synthesize_limb(tmp_path_factory.mktemp("limb") / "ref", N, CFG, progress=False, sampler=sampler)


def _cli(out, n):
    return [sys.executable, "-m", "biolab", "synth", "limb", "--complex", "left_arm", "--n", str(n), "-o", str(out),
            "--seed", "3", "--chunk", str(CHUNK)]


def test_killed_run_resumes_to_the_uninterrupted_dataset(tmp_path, dataset, sampler):
    reference = _arrays(dataset)
    out = tmp_path / "run"
    log = open(tmp_path / "run.stderr", "w")   # a pipe nobody reads would stall the child
    proc = subprocess.Popen(_cli(out, N), stdout=subprocess.DEVNULL, stderr=log, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    deadline, done = time.time() + 120, 0
    while time.time() < deadline and proc.poll() is None and done < CHUNK:
        try:
            done = open_dataset(out, layout=LAYOUT).attrs["n"]
        except (BiolabError, KeyError, FileNotFoundError):
            done = 0
        time.sleep(0.005)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)
    log.close()
    at_kill = open_dataset(out, layout=LAYOUT).attrs["n"]
    assert CHUNK <= at_kill < N, f"the kill must land mid-way (n={at_kill} of {N})"
    partial = _arrays(out)               # what the killed run declares complete is complete and correct
    for k in LAYOUT.arrays:
        np.testing.assert_array_equal(partial[k], reference[k][:at_kill], err_msg=k)
    synthesize_limb(out, N, CFG, progress=False, sampler=sampler)
    resumed = _arrays(out)               # another process, resumed: the same bytes
    for k in LAYOUT.arrays:
        np.testing.assert_array_equal(resumed[k], reference[k], err_msg=k)
    with pytest.raises(BiolabError, match="spp"):
        synthesize_limb(out, N, LimbSynthConfig(complex="left_arm", seed=3, chunk=CHUNK, spp=2), progress=False)


def test_labels_are_effector_minus_target_in_mujoco(dataset, sampler):
    a = _arrays(dataset)
    body = sampler.body
    m = body.model
    d = mujoco.MjData(m)
    site = body.group("left_arm").end_effector_site
    ball = body.cannon.balls[-1].geom
    eye_bodies = [body.eye_bodies[s] for s in ("left", "right")]
    for i in range(N):
        d.qpos[:] = a["qpos"][i]
        mujoco.mj_forward(m, d)
        np.testing.assert_allclose(a["label"][i], d.site_xpos[site] - d.geom_xpos[ball], atol=1e-6)
        np.testing.assert_allclose(a["target"][i], d.geom_xpos[ball], atol=1e-6)   # the red sphere is the target
        for e, b in enumerate(eye_bodies):
            to = d.geom_xpos[ball] - d.xpos[b]
            gaze = d.xmat[b].reshape(3, 3)[:, 2]          # the eye body's +z (the Body contract)
            assert np.degrees(np.arccos(np.clip(gaze @ to / np.linalg.norm(to), -1, 1))) < 1e-3
            np.testing.assert_allclose(a["eyes"][i, e], d.xpos[b], atol=1e-6)
    assert np.all(a["fixation_error"] < 1e-3)
    distance = np.linalg.norm(a["label"], axis=1)
    # the limb part of the way from a whole reach (tens of cm) to the target (about 0)
    assert distance.min() < 0.05 and distance.max() > 0.2


def test_onvs_are_the_live_scene_with_the_sphere_at_both_foveas(dataset, sampler):
    a = _arrays(dataset)
    body, d = sampler.body, sampler.body.data
    for i in (0, N - 1):                 # re-rendered from the stored state and seed: the stored ONVs
        d.qpos[:] = a["qpos"][i]
        mujoco.mj_forward(body.model, d)
        np.testing.assert_array_equal(sampler.render(a["seed"][i]).astype(np.float16), a["onv"][i])
    r = sampler.renderer.retinas
    for e in (0, 1):
        n = r[e].n
        fovea = np.argsort(np.linalg.norm(r[e].xy, axis=1))[:5]
        rgb = a["onv"][:, e].astype(float).reshape(N, 3, n)[:, :, fovea].mean(axis=2)
        # the ball's albedo is red: the foveal photoreceptors' red exceeds twice their green and blue,
        # lit or in shadow, unless the hand is in front of the sphere (a reach near its end)
        red = (rgb[:, 0] > 2 * rgb[:, 1]) & (rgb[:, 0] > 2 * rgb[:, 2])
        assert red.mean() >= 0.75, (e, red)


def _tiny_runs(dataset, tmp_path):
    from biolab.train import fit, load_model

    return [load_model(fit(dataset, tmp_path / eye, eye=eye, net={"hidden": [16, 8]}, epochs=2, batch=8,
                           progress=False)) for eye in ("left", "right")]


@pytest.fixture(scope="module")
def unseen(tmp_path_factory, sampler):
    cfg = LimbSynthConfig(complex="left_arm", seed=4, chunk=CHUNK)
    return synthesize_limb(tmp_path_factory.mktemp("unseen") / "data", 12, cfg, progress=False,
                           sampler=sampler.for_config(cfg))


def test_eval_table_against_direct_computation(dataset, unseen, tmp_path):
    from biolab.eval.limb import LimbVision, evaluate_limb

    left, right = _tiny_runs(dataset, tmp_path)
    table = evaluate_limb(left, right, unseen, n=12, out_dir=tmp_path / "ev", progress=False)
    a = _arrays(unseen)
    with torch.no_grad():
        est = [mod(torch.from_numpy(a["onv"][:, e].astype(np.float32))).numpy().astype(float)
               for e, mod in enumerate((left, right))]
    both = (est[0] + est[1]) / 2
    err = both - a["label"]
    sight = a["target"] - a["eyes"].mean(axis=1)
    sight /= np.linalg.norm(sight, axis=1, keepdims=True)
    depth = np.abs((err * sight).sum(axis=1))
    r = table.result["methods"]
    assert r["both"]["3d"]["median_cm"] == pytest.approx(100 * np.median(np.linalg.norm(err, axis=1)), rel=1e-4)
    assert r["both"]["depth"]["p95_cm"] == pytest.approx(100 * np.percentile(depth, 95), rel=1e-4)
    assert r["left"]["z"]["median_cm"] == pytest.approx(100 * np.median(np.abs(est[0][:, 2] - a["label"][:, 2])), rel=1e-4)
    near = np.linalg.norm(a["label"], axis=1) < 0.10
    assert r["both"]["3d_near"]["count"] == near.sum() > 0
    assert r["both"]["3d_near"]["median_cm"] == pytest.approx(100 * np.median(np.linalg.norm(err[near], axis=1)), rel=1e-4)
    mean = left.out_mean.numpy()
    assert r["baseline"]["x"]["median_cm"] == pytest.approx(100 * np.median(np.abs(mean[0] - a["label"][:, 0])), rel=1e-4)
    assert abs(r["baseline"]["y"]["r2"]) < 1.0 and r["baseline"]["y"]["r2"] <= 0.0 + 1e-9
    saved = json.loads((tmp_path / "ev" / "limb_eval.json").read_text())
    assert saved["methods"]["both"]["3d"] == r["both"]["3d"]
    assert "depth (along the cyclopean line of sight)" in table._repr_markdown_()
    assert table._repr_png_()[:8] == b"\x89PNG\r\n\x1a\n"
    vision = LimbVision([left, right])
    one = vision.estimate(a["onv"][0, 0], a["onv"][0, 1])
    assert set(one) == {"left_arm"} and one["left_arm"].shape == (3,)
    np.testing.assert_allclose(one["left_arm"], both[0], atol=1e-5)
    with pytest.raises(BiolabError, match="training data's seed"):
        evaluate_limb(left, right, dataset, n=4, progress=False)
    with pytest.raises(BiolabError, match="made the training data"):
        evaluate_limb(left, right, 3, n=4, out_dir=tmp_path / "x", progress=False)
    with pytest.raises(BiolabError, match="two left-eye models"):
        LimbVision([left, left])


def test_default_network_is_the_papers(dataset, tmp_path):
    from biolab.train import fit, load_model

    model = load_model(fit(dataset, tmp_path / "paper", eye="left", epochs=1, progress=False))
    assert model.net.num_parameters == 11_458_253
    assert model.meta["units"] == "m" and model.meta["outputs"] == ["dx", "dy", "dz"]
    assert torch.unique(model.in_scale).numel() == 1      # one input scale, as the foveation ONVs


def test_foveation_dnns_saccade_from_a_perturbed_gaze(tmp_path, sampler):
    """A stand-in foveation DNN that always answers (Δθ, Δφ) = (1°, 0): three saccades move the eye 3°."""
    from biolab.data.limb import FoveationDNNs
    from biolab.nets import ScaledNet, VisionDNN
    from biolab.reaching.episode import show_target
    from biolab.train import save_model

    net = VisionDNN(10800, 2, hidden=[4])
    with torch.no_grad():
        for p in net.layers[-1].parameters():
            p.zero_()
    model = ScaledNet(net, np.zeros(10800), np.ones(10800), [1.0, 0.0], [1.0, 1.0])
    save_model(tmp_path / "fov.pt", model, {"eye": "left", "dataset_attrs": {
        "format": "biolab.foveation/1", "layout": "noisy_log_polar", "layout_params": {}, "seeds": {"retina": 0}}})
    body = sampler.body
    dnns = FoveationDNNs((str(tmp_path / "fov.pt"), None))
    dnns.check_retina(body.eyes()[0])
    body.reset()
    pose = body.eyes()[0].to_world()      # eyes straight ahead: a target 0.5 m ahead, a little aside
    target = pose[:3, 3] + 0.5 * pose[:3, 2] + 0.05 * pose[:3, 0]
    show_target(body, target)
    ideal = {e.side: e.angles_to(target) for e in body.eyes()}
    calls = []
    dnns.foveate(body, target, lambda: calls.append(1) or np.zeros((2, 10800), np.float32),
                 np.array([[2.0, -1.0], [5.0, 5.0]]), saccades=3)
    left, right = body.eyes()
    assert len(calls) == 3
    assert (left.theta, left.phi) == pytest.approx((ideal["left"][0] + 2 + 3, ideal["left"][1] - 1), abs=1e-6)
    assert (right.theta, right.phi) == pytest.approx(ideal["right"], abs=1e-6)   # no model: ideal, unperturbed
    with pytest.raises(BiolabError, match="not a right-eye foveation DNN"):
        FoveationDNNs((None, str(tmp_path / "fov.pt")))


@pytest.mark.parametrize("argv, message", [
    (["synth", "limb", "--complex", "neck", "--n", "2"], "is not a limb; choose one of left_arm"),
    (["synth", "limb", "--complex", "left_arm", "--n", "0"], "n=0"),
    (["synth", "limb", "--complex", "left_arm", "--n", "2", "--chunk", "0"], "chunk=0"),
    (["synth", "limb", "--complex", "left_arm", "--n", "2", "--foveation", "nowhere.pt,"], "no foveation model file"),
    (["train", "limb", "nowhere"], "no dataset at nowhere"),
    (["eval", "limb", "nowhere.pt", "-", "7"], "no model file"),
])
def test_bad_input_is_one_line(argv, message, tmp_path, capsys):
    if argv[0] in ("synth", "train"):
        argv = [*argv, "-o", str(tmp_path / "out")]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("biolab: error:") and message in err and "\n" not in err


def test_train_limb_refuses_other_datasets_and_eval_refuses_other_models(dataset, tmp_path, capsys):
    assert main(["train", "foveation", str(dataset), "-o", str(tmp_path / "r")]) == 2
    assert "is a biolab.limb/1 dataset, not biolab.foveation/1" in capsys.readouterr().err
    from biolab.eval.limb import evaluate_limb
    from biolab.nets import ScaledNet, VisionDNN

    fov = ScaledNet(VisionDNN(10800, 2, hidden=[4]), np.zeros(10800), np.ones(10800), [0, 0], [1, 1])
    fov.meta = {"eye": "left", "dataset_attrs": {"format": "biolab.foveation/1"}}
    with pytest.raises(BiolabError, match="not a limb vision DNN"):
        evaluate_limb(fov, None, 5, out_dir=tmp_path / "e", progress=False)
    with pytest.raises(BiolabError, match="at least one"):
        evaluate_limb(None, None, 5, progress=False)
