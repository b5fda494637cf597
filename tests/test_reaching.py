"""Reaching and kicking episodes, their pictures and error plots, and ``biolab body reach``.

Oracles: the teacher's own protocol (:func:`biolab.control.reach_trials` on the same seed), MuJoCo's
kinematics of the start posture, and a pinhole projection of the hand and target through the
external view's camera.
"""

import json

import mujoco
import numpy as np
import pytest

from biolab.body import build_body
from biolab.cli import main
from biolab.control import reach_trials
from biolab.errors import BiolabError
from biolab.reaching import (ReachErrors, ReachSequence, draw_reach, plot_final_errors, reach_episodes,
                             run_reach)
from biolab.bridge.picture import PICTURE

SEED = 4  # trial 0 of seed 4: a 35 cm reach of the left arm to a target in front (within the eyes' range)
PATH, SETTLE = 0.4, 0.6  # a fast reach, to keep the test short


@pytest.fixture(scope="module")
def body():
    return build_body()


@pytest.fixture(scope="module")
def arm(body):
    episodes, report = reach_episodes(body, "left_arm", n=1, seed=SEED, duration=PATH, settle=SETTLE,
                                      frame_times=(0.0, 0.2, 0.6))
    return episodes[0], report


def test_episode_is_reach_trials_trial(body, arm):
    episode, report = arm
    # The same draws, the same teacher and protocol: the same trial as reach_trials (the target
    # sphere and the eyes turned to it change nothing of the arm's dynamics).
    truth = reach_trials(body, "left_arm", n=1, seed=SEED, duration=PATH, settle=SETTLE)
    assert report.distance == pytest.approx(truth.distance, abs=1e-9)
    # reach_trials reads the effector after mj_step, which leaves the positions of the step
    # before: its final error is this episode's distance one step (2 ms) before the end.
    assert truth.final_error == pytest.approx([episode.distance[-2]], abs=1e-9)
    assert report.final_error == [episode.distance[-1]]
    assert abs(episode.distance[-1] - episode.distance[-2]) < 1e-3
    assert episode.final_error < 0.03 and episode.start_distance > 0.3
    # The distance curve starts at the start posture's distance (MuJoCo's forward kinematics).
    m, d = body.model, mujoco.MjData(body.model)
    d.qpos[:] = episode.reach.start_qpos
    mujoco.mj_forward(m, d)
    start = d.site_xpos[body.group("left_arm").end_effector_site]
    assert episode.distance[0] == pytest.approx(np.linalg.norm(start - episode.reach.target), abs=1e-12)
    assert len(episode.time) == len(episode.distance) == 301 and episode.time[-1] == pytest.approx(SETTLE)
    assert np.isfinite(episode.residual).all() and 0 < episode.activation.mean() < 1


def test_target_sphere_stays_put(body, arm):
    episode, _ = arm
    ball = body.cannon.balls[-1]
    adr = body.model.jnt_qposadr[ball.joint]
    for state in episode.frames:
        np.testing.assert_allclose(state.qpos[adr:adr + 3], episode.reach.target, atol=1e-6)
    assert [s.time for s in episode.frames] == pytest.approx([0.0, 0.2, 0.6])


def test_any_policy_with_the_teacher_step_signature(body):
    m = body.model
    g = body.group("left_arm")
    calls = []

    def limp(data, target, velocity, acceleration):
        calls.append(np.asarray(target).copy())
        data.ctrl[g.actuators] = 0.0
        mujoco.mj_step(m, data)

    reach = draw_reach(body, "left_arm", np.random.default_rng(1))  # a target the falling arm does not pass
    episode = run_reach(body, reach, limp, duration=0.2, settle=0.3)
    assert len(calls) == 150 and np.isnan(episode.residual).all()
    # the path is handed to the policy: it starts at the hand, ends at the target
    np.testing.assert_allclose(calls[0], episode.effector[0], atol=1e-12)
    np.testing.assert_allclose(calls[-1], reach.target, atol=1e-12)
    assert episode.activation.max() < 0.02 and episode.final_error > 0.2  # the limp arm does not reach


def _project(point, origin, target, size):
    """Pixel (column, row) of a world point in external_view's camera (perspective, fov on x)."""
    w, h = size
    forward = (target - origin) / np.linalg.norm(target - origin)
    right = np.cross(forward, [0, 0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    v = point - origin
    f = (w / 2) / np.tan(np.radians(PICTURE["fov"]) / 2)
    # Mitsuba's look_at camera: image x grows to the camera's left-handed right (x = up × forward)
    x, y, z = v @ -right, v @ up, v @ forward
    return np.array([w / 2 - f * x / z, h / 2 - f * y / z])


def _mask(image, channel, ratio):
    other = [c for c in range(3) if c != channel]
    return (image[..., channel] > ratio * image[..., other].max(axis=-1)) & (image[..., channel] > 0.02)


def test_sequence_shows_the_arm_moving_to_the_target(body, arm, rgb):
    episode, _ = arm
    size = (162, 198)  # the default portrait framing, smaller
    seq = ReachSequence.render(body, episode, size=size, spp=4, retina_spp=1)
    assert len(seq.images) == len(seq.onvs) == 3 and seq.images[0].shape == (198, 162, 3)
    origin, target = seq.camera
    # the red sphere is where the camera projects the target
    red = np.argwhere(_mask(seq.images[0], 0, 6.0))
    assert len(red) > 10
    np.testing.assert_allclose(red.mean(axis=0)[::-1], _project(episode.reach.target, origin, target, size), atol=4)
    # the green arm (its muscles' tubes) moves in the picture as its muscles' projected paths move
    m, g = body.model, body.group("left_arm")
    scratch = mujoco.MjData(m)
    paths = []
    for state in episode.frames:
        state.restore(m, scratch)
        points = np.concatenate([scratch.wrap_xpos.reshape(-1, 3)[scratch.ten_wrapadr[t]:
                                                                   scratch.ten_wrapadr[t] + scratch.ten_wrapnum[t]]
                                 for t in g.tendons])
        pixels = np.array([_project(p, origin, target, size) for p in points])
        assert ((pixels >= 0) & (pixels < size)).all()  # the whole arm is in the picture
        paths.append(pixels.mean(axis=0))
    green = [np.argwhere(_mask(im, 1, 1.6)).mean(axis=0)[::-1] for im in seq.images]
    for k in (1, 2):
        moved, expected = green[k] - green[0], paths[k] - paths[0]
        # same direction, similar extent (visible pixels are not the paths' vertices: occlusion, tube ends)
        assert np.linalg.norm(expected) > 10
        assert moved @ expected / (np.linalg.norm(moved) * np.linalg.norm(expected)) > 0.85
        assert 0.5 < np.linalg.norm(moved) / np.linalg.norm(expected) < 1.5
    # both eyes look at the target: their foveas see the red sphere
    for k in range(2):
        retina = seq.onvs[0].retinas[k]
        centre = np.argsort(np.linalg.norm(retina.xy, axis=1))[:20]
        colour = seq.onvs[0].onv[k].reshape(3, -1)[:, centre].mean(axis=1)
        assert colour[0] > 2 * colour[1:].max()
    np.testing.assert_allclose(seq.distances(), episode.distance[[0, 100, 300]], atol=1e-9)
    assert seq._repr_png_()[:4] == b"\x89PNG"


def test_error_plots(arm):
    episode, report = arm
    fig = plot_final_errors([report, report])
    assert len(fig.axes) == 2
    assert sum(p.get_height() for p in fig.axes[0].patches) == len(report.final_error)
    curve, end = ReachErrors([episode], report).figure().axes[0].lines[:2]
    np.testing.assert_allclose(curve.get_ydata(), 100 * episode.distance)
    assert list(end.get_xdata()) == [PATH, PATH]  # the path's end, marked
    assert episode._repr_png_()[:4] == b"\x89PNG"


def test_cli_kick(tmp_path, capsys):
    png, report = tmp_path / "kick.png", tmp_path / "kick.json"
    status = main(["body", "reach", "--group", "right_leg", "--png", str(png), "--json", str(report),
                   "--frames", "0,1", "--size", "64,48", "--view-spp", "1", "--spp", "1", "--seed", "2"])
    assert status == 0 and png.read_bytes()[:4] == b"\x89PNG"
    summary = json.loads(report.read_text())
    assert summary["group"] == "right_leg" and summary["trials"] == 1
    assert summary["final_error_m"][0] < summary["distance_m"][0]
    assert "right_leg" in capsys.readouterr().out


@pytest.mark.parametrize("argv, word", [
    (["body", "reach", "--png", "x.png", "--frames", "0,later"], "--frames"),
    (["body"], "--png"),
])
def test_cli_errors_are_one_line(argv, word, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("biolab: error:") and word in err and "\n" not in err


def test_bad_input(body):
    with pytest.raises(BiolabError, match="reach: .neck. is not a limb"):
        draw_reach(body, "neck", np.random.default_rng(0))
    reach = draw_reach(body, "left_arm", np.random.default_rng(0))
    with pytest.raises(BiolabError, match="frame time"):
        run_reach(body, reach, frame_times=(2.0,))
    with pytest.raises(BiolabError, match="no frames"):
        ReachSequence.render(body, run_reach(body, reach, duration=0.01, settle=0.01))
