"""The cannon loop: its geometry against closed forms, the shots against MuJoCo's flight, the
interception with perfect eyes, the run's files, resume, video and the model cache, on small
configurations of the real code path (a 288-photoreceptor retina, tiny networks)."""

from __future__ import annotations

import csv
import json

import mujoco
import numpy as np
import pytest

from biolab.errors import BiolabError

SMALL = {"rings": 12, "angles": 24}
TINY_RECIPE = {"synth": {"n": 32, "seed": 1, "spp": 1, "batch": 8, "chunk": 16, "scene": "body",
                         "layout_params": SMALL},
               "train": {"epochs": 1, "batch": 16, "lr": 1e-3, "lr_decay": 0.0, "seed": 0, "patience": 10,
                         "net": {"hidden": [16, 8]}, "front": "red_on", "label_knee": 2.0}}


@pytest.fixture(scope="module")
def body():
    from biolab.body import build_body

    return build_body()


@pytest.fixture(scope="module")
def tiny_models(tmp_path_factory):
    """Tiny left/right foveation models trained on a body-scene dataset through the main job's cache."""
    from biolab.cannon.models import default_models

    return default_models(TINY_RECIPE, root=tmp_path_factory.mktemp("cache"), progress=False)


def test_eccentricity_errors_bin_the_held_out_pairs(tiny_models):
    import torch

    from biolab.cannon.models import eccentricity_errors
    from biolab.train import load_model
    from biolab.train.dataset import FoveationData

    model = load_model(tiny_models[0])
    data_dir = tiny_models[0].parent.parent / "data"
    bins = ((0, 30), (30, 90))
    table = eccentricity_errors(model, data_dir, "left", bins=bins)
    # oracle: the same split recomputed here, every informative validation pair in one bin
    data = FoveationData(data_dir, "left")
    rows = data.split(model.meta["config"]["seed"], model.meta["config"]["val_fraction"]).val
    x, y = (np.concatenate(a) for a in zip(*(data.read_chunk(i, r) for i, r in enumerate(rows) if r.size)))
    keep = data.informative(x)
    with torch.no_grad():
        err = np.linalg.norm(model(torch.from_numpy(x[keep])).numpy() - y[keep], axis=1)
    assert sum(r["pairs"] for r in table) == keep.sum()
    assert [(r["lo"], r["hi"]) for r in table] == list(bins)
    whole = eccentricity_errors(model, data_dir, "left", bins=((0, 90),))[0]
    assert whole["median"] == pytest.approx(np.median(err), rel=1e-5)
    assert whole["p90"] == pytest.approx(np.percentile(err, 90), rel=1e-5)
    assert all(r["p90"] >= r["median"] for r in table if r["pairs"])


def test_triangulate_closed_form():
    from biolab.cannon import triangulate

    target = np.array([0.2, -1.0, 1.1])
    origins = np.array([[0.03, 0.0, 1.2], [-0.03, 0.0, 1.2]])
    directions = (target - origins) / np.linalg.norm(target - origins, axis=1, keepdims=True)
    point, gap = triangulate(origins, directions)
    assert np.allclose(point, target, atol=1e-9) and gap < 1e-9
    # skew lines 20 cm apart disagree; parallel ones and lines meeting behind the eyes give nothing
    apart = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.2]])
    assert triangulate(apart, np.array([[0.0, 1.0, 0.0], [np.sqrt(0.5), np.sqrt(0.5), 0.0]])) is None
    assert triangulate(apart, np.array([[0.0, 1.0, 0.0], [0.0, 1.0, 0.0]])) is None
    assert triangulate(origins, -directions) is None


def _sight(point, eyes, noise_deg, rng):
    """Both eyes' lines of sight to ``point``, each turned by ``noise_deg`` in a random direction."""
    u = point - eyes
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    if noise_deg:
        k = rng.normal(size=(2, 3))
        k -= (k * u).sum(1, keepdims=True) * u
        k /= np.linalg.norm(k, axis=1, keepdims=True)
        a = np.radians(noise_deg * np.abs(rng.normal(size=(2, 1))))
        u = np.cos(a) * u + np.sin(a) * k
    return eyes, u


def test_tracker_fits_the_flight_to_the_lines_of_sight():
    from biolab.cannon import BallTracker

    g = np.array([0, 0, -9.81])
    p0, v0 = np.array([0.0, 2.5, 1.3]), np.array([0.1, -3.0, 1.5])   # from the muzzle to the eyes
    flight = lambda t: p0 + v0 * t + 0.5 * g * t * t  # noqa: E731
    eyes = np.array([[0.0315, 0.0, 1.2], [-0.0315, 0.0, 1.2]])
    tracker = BallTracker(g)
    with pytest.raises(BiolabError, match="needs"):
        tracker.fit()
    for t in np.arange(0, 0.5, 0.02):
        tracker.add(t, *_sight(flight(t), eyes, 0.0, None))
    assert np.allclose(tracker.predict([0.6, 0.7]), [flight(0.6), flight(0.7)], atol=1e-6)
    # with 0.5° errors per eye the triangulations scatter by decimetres while the ball is far;
    # the fit in angle predicts the arrival within centimetres, several times better; a frame
    # where a network lost the ball (20° off) barely moves it (6 noise draws)
    fits, tris, lost = [], [], []
    for seed in range(6):
        rng = np.random.default_rng(seed)
        noisy = BallTracker(g)
        for t in np.arange(0, 0.5, 0.02):
            noisy.add(t, *_sight(flight(t), eyes, 0.5, rng))
        fits.append(np.linalg.norm(noisy.predict([0.7])[0] - flight(0.7)))
        tri = noisy._triangulated_fit(noisy.sight_times[-1])
        tris.append(np.linalg.norm(tri[:3] + tri[3:] * 0.22 + 0.5 * g * 0.22 ** 2 - flight(0.7)))
        noisy.add(0.5, *_sight(flight(0.5), eyes, 20.0, rng))
        lost.append(np.linalg.norm(noisy.predict([0.7])[0] - flight(0.7)))
    assert np.median(fits) < 0.03 and max(fits) < 0.15 and np.all(np.array(fits) < 0.6 * np.array(tris)), (fits, tris)
    assert np.median(lost) < 0.05 and max(lost) < 0.2, lost


def test_a_warm_start_that_misses_the_sight_lines_is_fitted_again_from_the_triangulations(monkeypatch):
    """A first fit of four frames can go wrong (seed 0's shot 41 of the main job on one host: a
    ball rising at 32 m/s, 4.5 m off), and the Cauchy loss is flat so far from every frame: each
    fit warm-started from it stayed wrong while the eyes followed the ball within 1°, and no limb
    was sent. A warm-started fit that misses most sight lines by more than the loss's scale is
    made again from the triangulations and the lower cost kept: here the fit a fresh tracker
    makes of the same frames, to the bit. Without the restart the same start ends kilometres
    off. A warm start that explains the frames is fitted once."""
    from biolab.cannon import BallTracker
    from biolab.cannon import perception

    g = np.array([0, 0, -9.81])
    p0, v0 = np.array([0.0, 2.5, 1.3]), np.array([0.1, -3.0, 1.5])
    flight = lambda t: p0 + v0 * t + 0.5 * g * t * t  # noqa: E731
    eyes = np.array([[0.0315, 0.0, 1.2], [-0.0315, 0.0, 1.2]])

    def tracked(wrong: bool):
        tracker, rng = BallTracker(g), np.random.default_rng(0)
        for t in np.arange(0, 0.3, 0.02):
            tracker.add(t, *_sight(flight(t), eyes, 0.3, rng))
        if wrong:             # the previous frame's fit, as the loop's went wrong
            t0 = tracker.sight_times[-1]
            tracker._start = (t0 - 0.02, flight(t0) + np.array([0.0, 4.5, 0.5]), np.array([0.5, 32.0, -1.0]))
        return tracker

    fresh = tracked(False).fit()
    restarted = tracked(True).fit()
    for a, b in zip(fresh, restarted):
        np.testing.assert_array_equal(a, b)
    assert np.linalg.norm(tracked(False).predict([0.5])[0] - flight(0.5)) < 0.5
    monkeypatch.setattr(perception, "RESTART_SHARE", 1.0)      # never restart: the old tracker
    stuck = tracked(True)
    assert np.linalg.norm(stuck.predict([0.5])[0] - flight(0.5)) > 100
    monkeypatch.undo()
    calls, fit = [], BallTracker._robust_fit
    monkeypatch.setattr(BallTracker, "_robust_fit", lambda self, x, args: calls.append(1) or fit(self, x, args))
    tracker = tracked(False)
    tracker.fit()
    tracker.add(0.3, *_sight(flight(0.3), eyes, 0.3, np.random.default_rng(1)))
    tracker.fit()
    assert len(calls) == 2                                     # one fit a frame: no restart


def test_tracker_uses_the_familiar_size_distances():
    """Far away the lines of sight fix the flight's depth poorly; each eye's distance to within
    3% (the familiar-size cue's per-frame error) predicts the arrival 0.4 s ahead about 5x better
    (6 noise draws: median 7 cm against 35 cm)."""
    from biolab.cannon import BallTracker

    g = np.array([0, 0, -9.81])
    p0, v0 = np.array([0.0, 2.5, 1.3]), np.array([0.1, -3.0, 1.5])
    flight = lambda t: p0 + v0 * t + 0.5 * g * t * t  # noqa: E731
    eyes = np.array([[0.0315, 0.0, 1.2], [-0.0315, 0.0, 1.2]])
    plain, sized = [], []
    for seed in range(6):
        rng = np.random.default_rng(seed)
        a, b = BallTracker(g), BallTracker(g)
        for t in np.arange(0, 0.3, 0.02):           # the first 0.3 s, 2.5 m to 1.6 m away
            o, u = _sight(flight(t), eyes, 0.5, rng)
            d = np.linalg.norm(flight(t) - eyes, axis=1) * (1 + 0.03 * rng.normal(size=2))
            a.add(t, o, u)
            b.add(t, o, u, np.where(rng.random(2) < 0.2, np.nan, d))   # some frames without
        plain.append(np.linalg.norm(a.predict([0.7])[0] - flight(0.7)))
        sized.append(np.linalg.norm(b.predict([0.7])[0] - flight(0.7)))
    assert np.median(sized) < 0.3 * np.median(plain) and np.median(sized) < 0.1, (sized, plain)
    with pytest.raises(BiolabError, match="distances"):
        BallTracker(g).add(0.0, eyes, eyes, [1.0, -1.0])


def test_a_triangulation_far_nearer_than_the_familiar_size_distance_is_dropped():
    """At the cannon's distance a degree of network error can cross the lines of sight a few tens
    of cm from the face (seed 5's shot 67 of the main job: 0.19 m where the size cue said 2.4 m).
    Taken for the ball, such a point set the depth at which a lost eye was yoked onto the other's
    line of sight, and the eye turned 16° inwards. A triangulation nearer than SIZE_AGREEMENT of
    an eye's familiar-size distance is no hit; the frame's lines of sight and distances stay."""
    from biolab.cannon import BallTracker
    from biolab.cannon.perception import SIZE_AGREEMENT

    g = np.array([0, 0, -9.81])
    eyes = np.array([[0.0315, 0.0, 1.2], [-0.0315, 0.0, 1.2]])
    ball = np.array([0.1, 2.4, 1.3])
    near = eyes.mean(axis=0) + 0.19 * (ball - eyes.mean(axis=0)) / np.linalg.norm(ball - eyes.mean(axis=0))
    crossed, seen = _sight(near, eyes, 0.0, None), _sight(ball, eyes, 0.0, None)
    tracker = BallTracker(g)
    assert tracker.add(0.0, *crossed, [2.4, np.nan]) is None
    assert tracker.times == [] and len(tracker.sight_times) == 1 and tracker.distances[0][0] == 2.4
    assert tracker.add(0.02, *crossed) is not None                 # no cue: nothing to disagree with
    assert tracker.add(0.04, *seen, [2.4 * SIZE_AGREEMENT * 1.05, np.nan]) is not None   # the cue 2.4x off
    assert len(tracker.times) == 2


def test_tracker_jacobian_is_the_residuals_derivative():
    """The fit's closed-form Jacobian against central differences of its residuals."""
    from biolab.cannon import BallTracker

    rng = np.random.default_rng(4)
    tracker = BallTracker(np.array([0, 0, -9.81]))
    n = 7
    dt = np.linspace(-0.3, 0.0, n)
    o = rng.normal(0, 0.05, (n, 2, 3)) + [0, 0, 1.2]
    u = rng.normal(size=(n, 2, 3))
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    has_d = rng.random((n, 2)) < 0.6
    log_d = np.log(rng.uniform(1, 3, has_d.sum()))
    x = np.array([0.1, 2.0, 1.4, 0.2, -3.0, 1.0])
    cues = (np.linspace(-0.2, 0.0, 4), rng.normal(0, 0.5, (4, 3)), rng.uniform(0.05, 0.5, 4))
    for c in (None, cues):
        args = (dt, o, u, log_d, has_d, c)
        numeric = np.stack([(tracker._model(x + h, *args)[0] - tracker._model(x - h, *args)[0]) / 2e-6
                            for h in np.eye(6) * 1e-6], axis=1)
        np.testing.assert_allclose(tracker._model(x, *args)[1], numeric, atol=1e-7)
    assert tracker._model(x, dt, o, u, log_d[:0], np.zeros_like(has_d), None)[1].shape == (n * 6, 6)
    assert tracker._model(x, dt, o, u, log_d[:0], np.zeros_like(has_d), cues)[1].shape == (n * 6 + 12, 6)


def test_tracker_robust_fit_is_scipys_cauchy_least_squares():
    """The tracker's own reweighted Gauss-Newton against the oracle it replaced, scipy's
    ``least_squares(loss="cauchy")`` on the same residuals: noisy flights (0.5° per eye), some
    frames lost (20° off), size cues and limb vision cues, cold and warm starts, scipy solving
    tightly. The same minimum (0.5 mm in position, and in velocity over 0.5 s; a median of
    0.01 mm) and the same covariance (scipy's Gauss-Newton one from its result, to 1%)."""
    from scipy.optimize import least_squares

    from biolab.cannon import BallTracker
    from biolab.cannon.perception import ANGLE_SCALE_DEG

    g = np.array([0, 0, -9.81])
    p0, v0 = np.array([0.0, 2.5, 1.3]), np.array([0.1, -3.0, 1.5])
    flight = lambda t: p0 + v0 * t + 0.5 * g * t * t  # noqa: E731
    eyes = np.array([[0.0315, 0.0, 1.2], [-0.0315, 0.0, 1.2]])
    scale = np.sin(np.radians(ANGLE_SCALE_DEG))
    errors = []
    for seed in range(4):
        rng = np.random.default_rng(seed)
        tracker = BallTracker(g)
        for k, t in enumerate(np.arange(0, 0.4, 0.02)):
            lost = rng.random() < 0.15
            o, u = _sight(flight(t), eyes, 20.0 if lost else 0.5, rng)
            d = np.linalg.norm(flight(t) - eyes, axis=1) * (1 + 0.03 * rng.normal(size=2))
            tracker.add(t, o, u, d if seed % 2 else None,
                        flight(t)[None] + rng.normal(0, 0.05, (1, 3)) if seed >= 2 else None, [0.1])
            if not tracker.ready:
                continue
            start = tracker._start
            t0, p, v = tracker.fit()
            # the same problem the tracker just solved, from its own start
            if start is None:
                x0 = tracker._triangulated_fit(t0)
            else:
                dt0 = t0 - start[0]
                x0 = np.concatenate([start[1] + start[2] * dt0 + 0.5 * g * dt0 ** 2, start[2] + g * dt0])
            dist = np.array(tracker.distances)
            has_d = np.isfinite(dist)
            cues = None if not tracker.cue_times else (
                np.array(tracker.cue_times) - t0, np.array(tracker.cue_points), scale / np.array(tracker.cue_scales))
            args = (np.array(tracker.sight_times) - t0, np.array(tracker.origins), np.array(tracker.directions),
                    np.log(dist[has_d]), has_d, cues)
            ref = least_squares(lambda x: tracker._model(x, *args)[0], x0, jac=lambda x: tracker._model(x, *args)[1],
                                loss="cauchy", f_scale=scale, max_nfev=200, xtol=1e-12, ftol=1e-12, gtol=1e-12)
            errors.append(max(np.abs(p - ref.x[:3]).max(), 0.5 * np.abs(v - ref.x[3:]).max()))
            cov = np.linalg.pinv(ref.jac.T @ ref.jac) * (2.0 * ref.cost / max(ref.fun.size - 6, 1))
            np.testing.assert_allclose(tracker._cov, cov, rtol=1e-2, atol=1e-9)
    assert len(errors) > 50 and max(errors) < 5e-4 and np.median(errors) < 1e-5, (len(errors), max(errors))


def test_tracker_fit_keeps_the_ball_in_front_of_the_eyes():
    """A recorded first fit (four frames of shot 20 of the main job, ``tests/recorded/``) from
    which a plain Gauss-Newton step jumps behind the eyes (a sight line's sine residual does not
    tell front from back) and settles 5 m from the ball: the tracker's fit stays in front and
    finds scipy's minimum."""
    from pathlib import Path

    from scipy.optimize import least_squares

    from biolab.cannon import BallTracker
    from biolab.cannon.perception import ANGLE_SCALE_DEG

    rec = np.load(Path(__file__).parent / "recorded" / "tracker_behind_the_eyes.npz")
    tracker = BallTracker(rec["gravity"])
    args = (rec["dt"], rec["origins"], rec["directions"], rec["log_distances"], rec["has_distance"], None)
    x, _ = tracker._robust_fit(rec["start"], args)
    ref = least_squares(lambda x: tracker._model(x, *args)[0], rec["start"], jac=lambda x: tracker._model(x, *args)[1],
                        loss="cauchy", f_scale=np.sin(np.radians(ANGLE_SCALE_DEG)))
    np.testing.assert_allclose(x, ref.x, atol=1e-3)
    ahead = ((x[:3] - rec["origins"][-1]) * rec["directions"][-1]).sum(axis=1)
    assert np.all(ahead > 0.5), ahead


def test_tracker_weighs_position_estimates_by_their_scale():
    """Position estimates of the ball (the limb vision DNNs' cue) join the sight lines: exact ones
    pin a far flight's depth that 0.5° sight lines leave loose (6 noise draws); estimates scaled
    by an error far above theirs change the prediction little; among exact ones a wild one (2 m
    off) barely moves it."""
    from biolab.cannon import BallTracker

    g = np.array([0, 0, -9.81])
    p0, v0 = np.array([0.0, 2.5, 1.3]), np.array([0.1, -3.0, 1.5])
    flight = lambda t: p0 + v0 * t + 0.5 * g * t * t  # noqa: E731
    eyes = np.array([[0.0315, 0.0, 1.2], [-0.0315, 0.0, 1.2]])
    plain, pinned, loose, wild = [], [], [], []
    for seed in range(6):
        rng = np.random.default_rng(seed)
        trackers = [BallTracker(g) for _ in range(4)]
        for t in np.arange(0, 0.3, 0.02):
            o, u = _sight(flight(t), eyes, 0.5, rng)
            for tr in trackers:
                tr.add(t, o, u)
            for pinned_too in trackers[1::2]:
                pinned_too.add_points(t, flight(t)[None], [0.01])
            trackers[2].add_points(t, flight(t)[None] + rng.normal(0, 0.3, (1, 3)), [10.0])
        trackers[3].add_points(0.28, flight(0.28)[None] + [2.0, 0.0, 0.0], [0.01])
        for out, tr in zip((plain, pinned, loose, wild), trackers):
            out.append(np.linalg.norm(tr.predict([0.7])[0] - flight(0.7)))
    plain, pinned, loose, wild = map(np.array, (plain, pinned, loose, wild))
    assert np.median(pinned) < 0.2 * np.median(plain) and np.median(pinned) < 0.02, (pinned, plain)
    assert np.all(np.abs(loose - plain) < 0.05 + 0.2 * plain), (loose, plain)
    assert np.all(wild < pinned + 0.01), (wild, pinned)
    with pytest.raises(BiolabError, match="positive scales"):
        BallTracker(g).add_points(0.0, [[0.0, 1.0, 1.0]], [0.0])


def test_familiar_size_measures_the_distance_of_a_rendered_ball(body):
    """Calibrated on views of the ball at known places, the cue gives the distance of balls at
    other places from their images alone, against the exact distance."""
    from biolab.bridge import BodyScene
    from biolab.cannon import FamiliarSize, sight_lines
    from biolab.cannon.familiar_size import calibration_points, distance_for, photoreceptor_solid_angles
    from biolab.control.head import upright_forward
    from biolab.reaching import show_target

    # closed forms first: a ball of radius r at d covers 2π(1 − cos asin(r/d))
    d = np.array([0.3, 1.0, 2.5])
    assert np.allclose(distance_for(2 * np.pi * (1 - np.cos(np.arcsin(0.04 / d))), 0.04), d)
    eyes = body.eyes()
    cells = photoreceptor_solid_angles(eyes[0].retina)
    ecc = np.asarray(eyes[0].retina.eccentricity_deg)
    cap = 2 * np.pi * (1 - np.cos(np.radians(10.0)))     # the cells within 10° tile that cap
    assert cells[ecc < 10].sum() == pytest.approx(cap, rel=0.05) and (cells > 0).all()

    scene = BodyScene(body.model, body.data, body.geom_parts)
    cue = FamiliarSize.calibrated(body, scene, eyes)
    a, b = cue.lit_share
    assert 0 < a < 1 and 0 < b < 1 and "lit share" in repr(cue)
    assert cue._repr_png_()[:8] == b"\x89PNG\r\n\x1a\n"            # displays its calibration
    center = sight_lines(eyes, np.zeros((2, 2)))[0].mean(axis=0)
    errors = []
    for k, point in enumerate(calibration_points(body, center, upright_forward(body), n=12, seed=7)):
        show_target(body, point)
        looking = [e.looking_at(point) for e in eyes]
        scene.sync()
        onv = scene.renderer(looking, 1).render(seed=100 + k).onv
        origins, directions = sight_lines(looking, np.zeros((2, 2)))
        got = cue(onv, directions, np.zeros((2, 2)))
        errors.extend(got / np.linalg.norm(point - origins, axis=1) - 1)
    errors = np.abs(np.asarray(errors))
    assert np.isfinite(errors).mean() > 0.8, errors
    assert np.nanmedian(errors) < 0.06 and np.nanpercentile(errors, 80) < 0.15, errors
    # an eye that is off the ball gives no distance
    assert np.isnan(cue(onv, directions, np.array([[10.0, 0.0], [0.0, 0.0]]))[0])
    body.reset()


def _eyes_at(target, miss_left_deg=0.0):
    from dataclasses import replace

    from biolab import Binocular

    left, right = (replace(e, head=np.eye(4)).looking_at(target) for e in Binocular())
    return left.rotated(left.theta + miss_left_deg), right


def test_yoke_turns_the_eye_whose_fovea_lost_the_ball_onto_what_the_other_sees():
    from biolab.cannon import sight_lines, yoke

    target = np.array([0.3, -0.2, 1.5])
    left, right = _eyes_at(target, miss_left_deg=30.0)
    delta = np.array([[0.4, -0.2], [0.0, 0.0]])     # the lost left network asks for little
    origins, directions = sight_lines((left, right), delta)
    depth = float(np.linalg.norm(target - origins[1]))
    out = yoke((left, right), delta, origins, directions, depth, red=np.array([0.01, 2.0]))
    assert np.allclose(out[1], delta[1])                          # the kept eye keeps its own
    landed = left.rotated(left.theta + out[0, 0], left.phi + out[0, 1])
    assert np.allclose(landed.angles_to(target), (landed.theta, landed.phi), atol=1e-6)
    # both foveas still see red: neither is lost, the networks' rotations stand
    assert yoke((left, right), delta, origins, directions, depth, red=np.array([1.0, 2.0])) is delta


def test_foveal_red_counts_the_red_ball_on_the_fovea_only(body):
    from biolab.cannon import fovea_mask, foveal_red

    eyes = body.eyes(layout_params=SMALL)
    n = eyes[0].retina.n
    ecc = np.asarray(eyes[0].retina.eccentricity_deg)
    onv = np.full((2, 3 * n), 0.5)                                # grey everywhere
    onv[0, :n][ecc < 2] = 0.9                                     # a red spot on the left fovea
    onv[1, :n][ecc > 20] = 0.9                                    # red only far out on the right
    red = foveal_red(onv, fovea_mask(eyes))
    assert red[0] == pytest.approx(0.4 * (ecc < 2).sum()) and red[1] == 0


def test_lead_carries_the_gaze_along_the_predicted_flight():
    from biolab.cannon import BallTracker, lead, sight_lines

    g = np.array([0, -9.81, 0])
    p0, v0 = np.array([0.4, 0.2, 2.0]), np.array([-0.5, 1.0, -3.0])
    flight = lambda t: p0 + v0 * t + 0.5 * g * t * t  # noqa: E731
    left, right = _eyes_at(flight(0.3))
    tracker = BallTracker(g)
    for t in np.arange(0, 0.32, 0.02):
        eyes = _eyes_at(flight(t))
        tracker.add(t, *sight_lines(eyes, np.zeros((2, 2))))
    ahead = lead((left, right), tracker, 0.3, 0.02)
    for eye, turn in zip((left, right), ahead):
        moved = eye.rotated(eye.theta + turn[0], eye.phi + turn[1])
        assert np.allclose(moved.angles_to(flight(0.32)), (moved.theta, moved.phi), atol=1e-6)


def test_plan_takes_the_reached_point_that_needs_the_least_speed():
    from biolab.cannon import Workspace, plan
    from biolab.cannon.intercept import FRONT_M, GAP_SLACK_M

    class Straight:   # a flight along -y → +y at 1 m/s, height 1 m
        def predict(self, times):
            t = np.asarray(times, float)
            return np.stack([np.zeros_like(t), -1.0 + t, np.ones_like(t)], axis=1)

    spaces = {"left_arm": Workspace(np.array([[0.0, -0.5, 1.0], [0.0, -0.2, 1.0]])),
              "right_leg": Workspace(np.array([[0.0, -0.8, 0.5]]))}
    # the flight passes both reached points (gap 0); the hand waits at the later one, or the earlier
    for hand, y, t in (([0.0, -0.2, 1.0], -0.2, 0.8), ([0.0, -0.5, 1.0], -0.5, 0.5)):
        p = plan(Straight(), 0.0, spaces, eyes_y=0.1, effectors={"left_arm": hand, "right_leg": [0.0, -0.8, 0.5]})
        assert p.complex == "left_arm"
        assert p.point[1] == pytest.approx(y, abs=0.011) and p.time == pytest.approx(t, abs=0.011)
    # the leg's foot sits right under the flight's start, but its reach gap (0.5 m) is not a candidate's
    p = plan(Straight(), 0.0, spaces, eyes_y=0.1, effectors={"left_arm": [0.5, 0.5, 0.0], "right_leg": [0.0, -0.8, 0.9]})
    assert p.complex == "left_arm"
    kept = plan(Straight(), 0.0, spaces, eyes_y=0.1, effectors={"right_leg": [0.0, -0.8, 0.5]}, keep="right_leg")
    assert kept.complex == "right_leg" and 0.5 - 0.01 <= kept.distance <= 0.5 + GAP_SLACK_M
    assert plan(Straight(), 2.0, spaces, eyes_y=0.1, effectors={}) is None      # the ball has passed the eyes
    # a reached point within FRONT_M of the eyes' plane is not met there: the flight stops short of it
    beside = {"left_arm": Workspace(np.array([[0.0, 0.05, 1.0]]))}
    p = plan(Straight(), 0.0, beside, eyes_y=0.1, effectors={"left_arm": [0.0, 0.05, 1.0]})
    assert p.point[1] <= 0.1 - FRONT_M + 1e-9 and p.distance == pytest.approx(0.05 - (0.1 - FRONT_M), abs=0.015)


def test_a_limb_is_sent_only_for_a_sure_point_in_reach_and_a_passed_plan_is_made_again():
    from dataclasses import replace

    from biolab.cannon.intercept import Plan
    from biolab.cannon.loop import (COMMIT_GAP_M, COMMIT_LATE_SPREAD_M, COMMIT_LATEST_S, COMMIT_SPREAD_M, FREEZE_S,
                                    STALE_S, commits, frozen)

    near = Plan("left_leg", np.zeros(3), 1.0, 0.07)
    early, late = 1.0 - COMMIT_LATEST_S - 0.05, 1.0 - COMMIT_LATEST_S + 0.05
    assert commits(near, 0.9 * COMMIT_SPREAD_M, early) and not commits(near, 1.1 * COMMIT_SPREAD_M, early)
    assert commits(near, 0.9 * COMMIT_LATE_SPREAD_M, late) and not commits(near, 1.1 * COMMIT_LATE_SPREAD_M, late)
    # shot 71's first plan (the main job, 50 Hz): 0.17 s ahead, its spread under the late limit,
    # 2.19 m from the left leg's reach; the leg went for it and missed
    bogus = Plan("left_leg", np.array([0.101, -2.441, 2.001]), 0.27, 2.19)
    assert not commits(bogus, 0.242, 0.10) and commits(replace(bogus, distance=COMMIT_GAP_M), 0.242, 0.10)
    # the time is kept from FREEZE_S before the plan's time until STALE_S after it
    assert not frozen(None, 0.5) and not frozen(near, 1.0 - FREEZE_S - 0.01)
    assert frozen(near, 1.0 - FREEZE_S + 0.01) and frozen(near, 1.0) and frozen(near, 1.0 + STALE_S - 0.01)
    assert not frozen(near, 1.0 + STALE_S + 0.01)


def test_a_limb_whose_aim_leaves_its_reach_hands_the_ball_over_to_one_the_rule_sends(body):
    from biolab.cannon import CannonLoop, Workspace, plan
    from biolab.cannon.intercept import GAP_SLACK_M
    from biolab.cannon.loop import HANDOVER_GAP_M, _Flight

    class Low:   # a sure flight along -y → +y at 1 m/s, 0.3 m up (a ball aimed at a leg)
        ready = True

        def predict(self, times):
            t = np.asarray(times, float)
            return np.stack([np.full_like(t, 0.2), -1.0 + t, np.full_like(t, 0.3)], axis=1)

        def spread(self, time):
            return 0.01

    loop = CannonLoop(None, None, seed=0, body=body)
    loop.ready()
    d = body.data
    reached = np.array([[0.2, -0.5, 0.3]])
    loop.workspaces = {"left_arm": Workspace(reached + [0.0, 0.0, 0.5]), "left_leg": Workspace(reached)}
    effectors = loop._effectors()
    arm = body.group("left_arm").actuators
    flight = _Flight(None, None, 0.0, np.zeros(3), Low(), 0.0, None, limb="left_arm")
    kept = plan(flight.tracker, 0.0, loop.workspaces, 0.0, effectors, keep="left_arm")
    assert 0.5 - 0.01 <= kept.distance <= 0.5 + GAP_SLACK_M and kept.distance > HANDOVER_GAP_M
    d.ctrl[arm] = 0.7                                   # the arm on its way
    free = loop._hand_over(flight, 0.1, kept)
    assert free.complex == "left_leg" and free.distance <= GAP_SLACK_M
    assert flight.limb is None and flight.handed_from == "left_arm" and flight.handover_time == 0.1
    assert np.array_equal(d.ctrl[arm], loop.hold["left_arm"]) and not np.isfinite(flight.closest)
    # the rule, free to choose, sends the same limb, or a limb it is not yet sure of: the limb keeps it
    for spaces, spread in (({"left_arm": Workspace(reached), "left_leg": Workspace(reached + 0.4)}, 0.01),
                           (dict(loop.workspaces), 1.0)):
        loop.workspaces = spaces
        flight = _Flight(None, None, 0.0, np.zeros(3), Low(), 0.0, None, limb="left_arm")
        flight.tracker.spread = lambda time, s=spread: s
        assert loop._hand_over(flight, 0.1, kept) is kept and flight.limb == "left_arm" and not flight.handed_from


def test_the_loop_hands_over_once_when_the_kept_aim_leaves_its_reach(body, monkeypatch):
    """The frame's wiring: a kept plan beyond HANDOVER_GAP_M for HANDOVER_AFTER_S asks the free
    rule, once a shot."""
    from dataclasses import replace

    import biolab.cannon.loop as loop_module
    from biolab.cannon import CannonLoop
    from biolab.cannon.loop import HANDOVER_AFTER_S, HANDOVER_GAP_M

    real, kept, asked = loop_module.plan, [], []

    def drifting(tracker, now, spaces, eyes_y, effectors, keep=None):
        p = real(tracker, now, spaces, eyes_y, effectors, keep=keep)
        if p is not None and keep is not None:     # every kept aim drifts out of reach
            kept.append(now)
            return replace(p, distance=HANDOVER_GAP_M + 0.01)
        if p is not None and kept:                 # the free rule, asked after a limb was sent
            asked.append(now)
            return replace(p, complex="left_leg" if p.complex != "left_leg" else "right_leg")
        return p

    monkeypatch.setattr(loop_module, "plan", drifting)
    result = CannonLoop(None, None, seed=0, body=body).shoot(0)
    assert len(asked) == 1 and len(kept) > 1 and result.handed_from and result.handed_from != result.limb
    assert result.handover_time == asked[0] == result.plan_time
    assert asked[0] == pytest.approx(kept[0] + HANDOVER_AFTER_S)     # beyond reach on three frames


def test_shots_are_reproducible_and_fly_through_their_point(body):
    from biolab.cannon import AIM_SHARES, draw_shot

    a, b = draw_shot(body, 7, 3), draw_shot(body, 7, 3)
    assert a.aim == b.aim and np.array_equal(a.point, b.point) and a.flight_time == b.flight_time
    assert not np.array_equal(draw_shot(body, 7, 4).point, a.point)
    assert a.aim in AIM_SHARES and 0.7 <= a.flight_time <= 1.0
    # oracle: MuJoCo's own flight of the fired ball, contacts off
    m, d = body.model, body.data
    ball = body.cannon.fire(a.speed, direction=a.velocity)
    m.geom_contype[ball.geom] = m.geom_conaffinity[ball.geom] = 0
    while d.time < a.flight_time - 1e-9:
        mujoco.mj_step(m, d)
    assert np.linalg.norm(ball.position(d) - a.point) < 0.01
    body.reset()
    assert a.point[1] < body.head_pose()[1, 3] - 0.1                # in front of the eyes


def test_perfect_eyes_intercept(body):
    """The motor side alone: tracked with perfect eyes, the aimed limb meets the ball."""
    from biolab.cannon import CannonLoop

    loop = CannonLoop(None, None, seed=0, body=body)
    result = loop.shoot(0)    # one of the 88 of 100 this motor side intercepts (docs/cannon.md)
    assert result.intercepted and result.touched == result.limb == result.aim
    # every frame shows the world at its own time, so perfect lines of sight fit the flight exactly
    assert result.aim_error < 1e-3 and result.foveation_error < 3
    # the teacher executes its plan to within centimetres (0.016 m on this shot): the limb's share
    # of a miss, measured against the path the loop planned
    assert 0 < result.path_error < 0.04 and result.clearance == 0
    assert result.frames and all(f.triangulated for f in result.frames)
    # the vision rate changes between shots, rounded to whole 2 ms steps (40 Hz: every 12 steps)
    loop.vision_hz = 40
    assert loop.every == 12 and loop.vision_hz == pytest.approx(1 / 0.024) and loop.config["vision_hz"] == loop.vision_hz
    slower = loop.shoot(0)
    assert np.allclose(np.diff([f.time for f in slower.frames]), 0.024)
    assert slower.intercepted and len(slower.frames) < len(result.frames)
    with pytest.raises(BiolabError, match=r"vision_hz=5 .*\[10, 250\]"):
        loop.vision_hz = 5
    assert loop.every == 12
    with pytest.raises(BiolabError, match="neither"):
        CannonLoop(object(), None, body=body)


def test_run_writes_resumes_and_records(tmp_path, tiny_models, body, monkeypatch):
    """The real networks' path (tiny models): files, resume after a cut line, video, config guard."""
    from PIL import Image

    from biolab.cannon import CannonLoop
    from biolab.cannon.run import load_report, run_cannon
    from biolab.train import load_model

    left, right = (load_model(p) for p in tiny_models)
    loop = CannonLoop(left, right, seed=2, passive=True, vision_hz=25, body=body)
    out = tmp_path / "run"
    first = run_cannon(loop, 2, out, progress=False, video_shots=(1,), models=tiny_models)
    for name in ("config.json", "shots.jsonl", "shots.csv", "frames.csv", "metrics.json", "cannon.gif"):
        assert (out / name).is_file(), name
    summary = json.loads((out / "metrics.json").read_text())
    assert summary["shots"] == 2 and 0 <= summary["interception_rate"] <= 1
    assert [m["index"] for m in summary["missed"]] == [r.index for r in first.results if not r.intercepted]
    frames = list(csv.DictReader((out / "frames.csv").open()))
    assert len(frames) == sum(len(r.frames) for r in first.results)
    float(frames[0]["error_left"]); assert "np." not in frames[0]["delta_left"]  # plain numbers
    gif = Image.open(out / "cannon.gif")
    assert gif.n_frames == -(-len(first.results[1].frames) // 2)
    assert gif.size[0] == 360 + 2 * 270 + 3 * 4
    band = np.asarray(gif.convert("RGB"))[2:14, :140]            # the caption: white text on a dark band
    assert (band.min(axis=2) > 200).any() and (band.max(axis=2) < 40).mean() > 0.3
    # a kill mid-write leaves a cut last line: that shot is fired again, the others are kept
    lines = (out / "shots.jsonl").read_text().splitlines()
    (out / "shots.jsonl").write_text(lines[0] + "\n" + lines[1][:40])
    fired = []
    shoot = loop.shoot
    loop.shoot = lambda k: fired.append(k) or shoot(k)
    again = run_cannon(loop, 3, out, progress=False, models=tiny_models)
    loop.shoot = shoot
    assert fired == [1, 2]
    assert again.results[1].row()["touched"] == first.results[1].row()["touched"]
    assert [f.delta_left for f in again.results[1].frames] == [f.delta_left for f in first.results[1].frames]
    assert len(load_report(out).results) == 3
    # the same loop without the familiar-size cue is another configuration
    other = CannonLoop(left, right, seed=2, passive=True, vision_hz=25, body=body, familiar_size=False)
    assert other.size is None and loop.size is not None and not other.config["familiar_size"]
    with pytest.raises(BiolabError, match="another configuration"):
        run_cannon(other, 3, out, progress=False, models=tiny_models)
    # both eyes' files are called model.pt: each has its own digest, so swapped eyes are refused
    digests = json.loads((out / "config.json").read_text())["models"]
    assert len(digests) == 2 and digests[0] != digests[1]
    with pytest.raises(BiolabError, match="another configuration"):
        run_cannon(loop, 3, out, progress=False, models=tiny_models[::-1])
    # so is the same loop under another rule (an older lab's run): the rule's constant is recorded
    import biolab.cannon.loop as loop_module

    assert json.loads((out / "config.json").read_text())["rules"]["loop.HANDOVER_GAP_M"] == loop_module.HANDOVER_GAP_M
    with monkeypatch.context() as patch:
        patch.setattr(loop_module, "HANDOVER_GAP_M", 0.3)
        with pytest.raises(BiolabError, match="another configuration"):
            run_cannon(loop, 3, out, progress=False, models=tiny_models)
    # the main job's way (other_run="move"): the other run is kept aside whole, and a new one starts
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    moved = run_cannon(other, 1, out, progress=False, models=tiny_models, other_run="move")
    kept = [p for p in tmp_path.iterdir() if p.name.startswith("run-")]
    assert len(kept) == 1 and {p.name: p.read_bytes() for p in kept[0].iterdir()} == before
    assert len(moved.results) == 1 and not json.loads((out / "config.json").read_text())["familiar_size"]
    # the same old configuration again: kept beside the first, numbered, both whole
    (out / "config.json").write_text((kept[0] / "config.json").read_text())
    again = {p.name: p.read_bytes() for p in out.iterdir()}
    run_cannon(other, 1, out, progress=False, models=tiny_models, other_run="move")
    second = tmp_path / f"{kept[0].name}-2"
    assert {p.name: p.read_bytes() for p in second.iterdir()} == again
    assert {p.name: p.read_bytes() for p in kept[0].iterdir()} == before
    with pytest.raises(BiolabError, match="other_run"):
        run_cannon(other, 1, out, progress=False, models=tiny_models, other_run="delete")


def test_model_cache_is_reused_and_keyed_by_recipe(tmp_path, monkeypatch, tiny_models):
    import biolab.train
    from biolab.cannon.models import default_models, recipe_key

    root = tiny_models[0].parents[2]
    monkeypatch.setattr(biolab.train, "fit", lambda *a, **k: pytest.fail("cached models were retrained"))
    assert default_models(TINY_RECIPE, root=root, progress=False) == tiny_models
    changed = json.loads(json.dumps(TINY_RECIPE))
    changed["train"]["epochs"] = 2
    assert recipe_key(changed) != recipe_key(TINY_RECIPE)


def test_body_scene_pairs_see_the_ball_where_the_label_says(tmp_path):
    """Labels against the eye's own angles to the ball's world position; the fovea sees red."""
    from biolab.data import SynthConfig
    from biolab.data.body_scene import BodyPairRenderer
    from biolab.data.foveation import make_chunk

    cfg = SynthConfig(seed=5, spp=1, batch=8, chunk=16, scene="body", layout_params=SMALL)
    renderer = cfg.renderer()
    assert isinstance(renderer, BodyPairRenderer)
    chunk = make_chunk(cfg, renderer, 0)
    assert np.allclose(chunk["target"][:4], chunk["target"][0]) and not np.allclose(chunk["target"][4], chunk["target"][0])
    head = renderer.head
    eyes = renderer.body.eyes(layout_params=SMALL)
    for i in range(0, 16, 5):
        world = head[:3, :3] @ chunk["target"][i] + head[:3, 3]
        for e, eye in enumerate(eyes):
            theta, phi = eye.angles_to(world)
            g = chunk["gaze"][i, e]
            assert (g[0] + chunk["label"][i, e, 0] - theta + 180) % 360 - 180 == pytest.approx(0, abs=1e-4)
            assert g[1] + chunk["label"][i, e, 1] == pytest.approx(phi, abs=1e-4)
    # ONVs of a ball on the line of sight are red at the fovea
    n = renderer.features // 3
    layout = eyes[0].retina
    central = np.argsort(np.linalg.norm(layout.xy, axis=1))[:4]
    onv = chunk["onv"].astype(float).reshape(16, 2, 3, n)
    ecc = chunk["eccentricity"]
    on, off = ecc < 1.0, ecc > 20.0
    assert on.any() and off.any()
    red = (onv[..., 0, :][..., central] - onv[..., 1, :][..., central]).mean(axis=-1)
    # most foveated views see red there (the rest: the ball behind a posed limb, or a far ball's
    # 0.8° disc beside the few central photoreceptors of this small retina)
    assert np.mean(red[on] > 0.02) >= 0.6 and red[on].mean() > red[off].mean() + 0.05
    apart = chunk["target"][:4] + np.arange(4)[:, None] * [0.01, 0, 0]
    with pytest.raises(BiolabError, match="share their target"):
        renderer.render(apart, chunk["radius"][:4], chunk["gaze"][:4], [1])


def test_cli_errors_are_one_line(capsys):
    from biolab.cli import main

    assert main(["run", "cannon", "--left", "x.pt", "-o", "/tmp/never"]) == 2
    assert "both --left and --right" in capsys.readouterr().err
    assert main(["run", "cannon", "--video", "a,b", "-o", "/tmp/never"]) == 2
    assert "--video" in capsys.readouterr().err
    assert main(["run", "cannon", "--limb", "/tmp/never/voluntary.pt", "-o", "/tmp/never"]) == 2
    assert "no model file at /tmp/never/voluntary.pt" in capsys.readouterr().err
    assert main(["run", "cannon", "--reflex", "/tmp/never/reflex.pt", "-o", "/tmp/never"]) == 2
    assert "no model file at /tmp/never/reflex.pt" in capsys.readouterr().err
    assert main(["run", "cannon", "--limb-vision", "/tmp/never/limb.pt", "-o", "/tmp/never"]) == 2
    assert "no model file at /tmp/never/limb.pt" in capsys.readouterr().err


def test_a_neck_coordination_or_voluntary_dnn_turns_the_head_in_the_loop(tmp_path, body, tiny_models, monkeypatch):
    """``neck=``: the head controller of every shot runs the network (its commands carry the
    network's activations), the run's configuration says so, a model that is not a neck DNN is
    refused when the loop is built, and a voluntary DNN replaces the whole teacher."""
    from biolab.cannon import CannonLoop, networks_online
    from biolab.control import HeadController
    from biolab.data.motor import MotorSynthConfig, synthesize_motor
    from biolab.train import fit, load_model

    data = synthesize_motor(tmp_path / "neck", 2, MotorSynthConfig(complex="neck", chunk=1, duration=0.1, settle=0.12),
                            progress=False, body=body)
    neck = load_model(fit(data, tmp_path / "run", eye="coordination", epochs=1, net={"hidden": [8]},
                          val_fraction=0.5, progress=False))
    loop = CannonLoop(None, None, seed=0, body=body, neck=neck)
    assert loop.config["neck"] == "coordination DNN" and "neck" not in CannonLoop(None, None, body=body).config
    made = []

    class Recording(HeadController):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            made.append(self)

    monkeypatch.setattr("biolab.control.HeadController", Recording)
    result = loop.shoot(0)
    head = made[-1]
    assert head.policy is not None and head.policy.model is neck and head.every == loop.head_every
    assert head.last is not None and head.last.desired is not None and result.frames
    with pytest.raises(BiolabError, match="must be a neck coordination DNN"):
        CannonLoop(None, None, body=body, neck=load_model(tiny_models[0]))
    # A neck voluntary DNN takes the place of the whole teacher: no demand computed.
    voluntary = load_model(fit(data, tmp_path / "vol", eye="voluntary", epochs=1, net={"hidden": [8]},
                               val_fraction=0.5, progress=False))
    reflex = load_model(fit(data, tmp_path / "ref", eye="reflex", base_model=tmp_path / "vol" / "model.pt", epochs=1,
                            net={"hidden": [8]}, val_fraction=0.5, progress=False))
    loop = CannonLoop(None, None, seed=0, body=body, neck=voluntary, reflexes=[reflex])
    assert loop.config["neck"] == "voluntary DNN" and loop.config["reflexes"] == ["neck"]
    assert networks_online(loop.config) == {"foveation": 0, "limb_vision": 0, "voluntary": 1, "reflex": 1,
                                            "coordination": 0, "paper_dnns": 2}
    loop.shoot(0)
    head = made[-1]
    assert head.policy.voluntary is voluntary and head.last.demand is None and head.every == loop.head_every
    assert head.policy.reflex is reflex
    # a reflex adjusts a voluntary DNN: not the teacher's neck, not the coordination DNN's
    for neck_model in (None, neck):
        with pytest.raises(BiolabError, match="adjusts the neck's voluntary DNN; give that too"):
            CannonLoop(None, None, body=body, neck=neck_model, reflexes=[reflex])
    with pytest.raises(BiolabError, match="at most one reflex DNN per complex.*a second neck"):
        CannonLoop(None, None, body=body, neck=voluntary, reflexes=[reflex, reflex])
    with pytest.raises(BiolabError, match="the neck's reflex must be a neck reflex DNN, not a neck voluntary"):
        CannonLoop(None, None, body=body, neck=voluntary, reflexes=[voluntary])


def _clearance_oracle(loop, monkeypatch) -> list:
    """After every physics step of the loop's shots, the signed distances between the ball and the
    right arm's geoms from MuJoCo's collision detection with a margin on the fired ball (every
    pair within it becomes a contact with its distance), on the step's own geom poses."""
    import copy

    from biolab.cannon.loop import CLEARANCE_WITHIN_M

    gaps, touching, copies = [], loop.touching, {}

    def recording(ball_geom):
        if ball_geom not in copies:         # the model as the shot fired its ball
            m = copy.deepcopy(loop.body.model)
            m.geom_margin[ball_geom] = CLEARANCE_WITHIN_M
            copies[ball_geom] = m, mujoco.MjData(m)
        m, d = copies[ball_geom]
        live = loop.body.data
        d.geom_xpos[:], d.geom_xmat[:] = live.geom_xpos, live.geom_xmat
        mujoco.mj_collision(m, d)
        limb = loop.parts[[g for c in d.contact[:d.ncon] for g in c.geom if ball_geom in c.geom and g != ball_geom]]
        dist = [c.dist for c in d.contact[:d.ncon] if ball_geom in c.geom]
        gaps.extend(max(x, 0.0) for x, part in zip(dist, limb) if part == "right_arm")
        return touching(ball_geom)

    monkeypatch.setattr(loop, "touching", recording)
    return gaps


def test_limb_voluntary_dnns_take_their_limbs_teachers_place_in_the_loop(tmp_path, body, monkeypatch):
    """``limbs=``: the chosen limb's activations are its voluntary DNN's (clipped to [0, 1]) for
    the plan ``motor_lead_s`` ahead, its teacher is never asked, the configuration names the
    networks and the lead, and a model that is not one
    limb's voluntary DNN, or a second one for a limb, is refused when the loop is built."""
    from biolab.cannon import CannonLoop
    from biolab.control import MinimumJerk, NetworkPolicy
    from biolab.data.motor import MotorSynthConfig, synthesize_motor
    from biolab.train import fit, load_model

    data = synthesize_motor(tmp_path / "arm", 2, MotorSynthConfig(complex="right_arm", chunk=1, duration=0.1, settle=0.12),
                            progress=False, body=body)
    arm = load_model(fit(data, tmp_path / "vol", eye="voluntary", objective=True, epochs=1, net={"hidden": [8]},
                         val_fraction=0.5, progress=False))
    loop = CannonLoop(None, None, seed=0, body=body, limbs=[arm], motor_lead_s=0.05)
    assert loop.config["limbs"] == {"right_arm": "voluntary DNN"} and loop.config["motor_lead_s"] == 0.05
    assert not {"limbs", "motor_lead_s"} & set(CannonLoop(None, None, body=body).config)
    calls, ats, leads = [], [], []
    activations, at = NetworkPolicy.activations, MinimumJerk.at

    def recording(self, features, data, reference, held=None):
        # the limb's path asked twice a solve: now (the path error), then motor_lead_s ahead (the network)
        (now, _), (ahead, led) = ats[-2:]
        assert reference is led
        leads.append(ahead - now)
        calls.append(activations(self, features, data, reference, held))
        return calls[-1]

    def at_recorded(self, t):
        ats.append((t, at(self, t)))
        return ats[-1][1]

    import biolab.control.muscles as muscles

    arm_muscles, targets = loop.teachers["right_arm"].actuators, []
    reach = muscles.ctrl_for_activation

    def reaching(model, data, actuators, target):
        if np.array_equal(actuators, arm_muscles):
            targets.append(np.array(target))
        return reach(model, data, actuators, target)

    monkeypatch.setattr(NetworkPolicy, "activations", recording)
    monkeypatch.setattr(MinimumJerk, "at", at_recorded)
    monkeypatch.setattr(muscles, "ctrl_for_activation", reaching)
    monkeypatch.setattr(loop.teachers["right_arm"], "command", lambda *a, **k: pytest.fail("the teacher was asked"))
    oracle = _clearance_oracle(loop, monkeypatch)
    result = loop.shoot(0)        # perfect eyes send the right arm for shot 0
    # the stand-in network misses: its limb's gap to the ball, against MuJoCo's own contacts
    assert not result.intercepted and result.clearance == pytest.approx(min(oracle), abs=1e-6)
    assert result.limb == "right_arm" and len(calls) > 10 and all(c.shape == (len(arm_muscles),) for c in calls)
    np.testing.assert_allclose(leads, 0.05, atol=1e-12)
    # solved every motor_steps steps, held in between: the arm's last target is the last output, clipped
    np.testing.assert_array_equal(targets[-1], np.clip(calls[-1], 0.0, 1.0))
    assert len(targets) > loop.motor_steps * (len(calls) - 1)
    coordination = load_model(fit(data, tmp_path / "co", eye="coordination", epochs=1, net={"hidden": [8]},
                                  val_fraction=0.5, progress=False))
    with pytest.raises(BiolabError, match="must be a right_arm voluntary DNN, not a right_arm coordination"):
        CannonLoop(None, None, body=body, limbs=[coordination])
    with pytest.raises(BiolabError, match="at most one voluntary DNN per limb.*a second right_arm"):
        CannonLoop(None, None, body=body, limbs=[arm, arm])


def test_a_limbs_reflex_dnn_adjusts_its_voluntary_dnn_once_the_plan_has_ended(tmp_path, body, monkeypatch):
    """``reflexes=``: the limb's voluntary DNN gives its activations without the reflex while the
    plan runs; from the step the plan ends on, the reflex reads the strains against the muscle
    lengths of that step, and the muscles' targets are the sum of both, clipped to [0, 1]."""
    import torch

    from biolab.cannon import CannonLoop
    from biolab.control import NetworkPolicy
    from biolab.data.motor import MotorSynthConfig, synthesize_motor
    from biolab.train import fit_motor, load_model

    data = synthesize_motor(tmp_path / "arm", 2, MotorSynthConfig(complex="right_arm", chunk=1, duration=0.1, settle=0.12),
                            progress=False, body=body)
    # He-normal output layers: a reflex started at zero may keep "no adjustment" after one epoch
    paths = fit_motor(data, tmp_path / "run", voluntary_objective=True, epochs=1, net={"hidden": [8], "zero_output": False},
                      val_fraction=0.5, progress=False)
    arm, reflex = load_model(paths["voluntary"]), load_model(paths["reflex"])
    loop = CannonLoop(None, None, seed=0, body=body, limbs=[arm], reflexes=[reflex])
    assert loop.config["reflexes"] == ["right_arm"] and loop.limb_models["right_arm"].policy.reflex is reflex
    calls = []
    activations = NetworkPolicy.activations

    def recording(self, features, data, reference, held=None):
        a = activations(self, features, data, reference, held)
        with torch.no_grad():
            x = torch.from_numpy(features.voluntary(data, reference)[:features.voluntary_inputs].astype(np.float32))[None]
            alone = arm(x)[0].double().numpy()
        calls.append((data.time, None if held is None else held.copy(), features.lengths(data), a, alone))
        return a

    monkeypatch.setattr(NetworkPolicy, "activations", recording)
    result = loop.shoot(0)        # perfect eyes send the right arm for shot 0
    assert result.limb == "right_arm"
    during = [c for c in calls if c[1] is None]
    after = [c for c in calls if c[1] is not None]
    assert during and after and calls.index(after[0]) == len(during)     # once held, held to the shot's end
    np.testing.assert_array_equal(after[0][1], after[0][2])             # the lengths of the step the plan ended on
    assert all(np.array_equal(c[1], after[0][1]) for c in after)
    assert all(np.allclose(a, alone, rtol=1e-5, atol=1e-6) for _, _, _, a, alone in during)   # numpy, to rounding
    assert not np.allclose(after[-1][3], after[-1][4])                  # the reflex's adjustment
    with pytest.raises(BiolabError, match="the right_arm reflex DNN adjusts that limb's voluntary DNN; give that too"):
        CannonLoop(None, None, body=body, reflexes=[reflex])
    with pytest.raises(BiolabError, match="the right_arm's reflex must be a right_arm reflex DNN, not a right_arm voluntary"):
        CannonLoop(None, None, body=body, limbs=[arm], reflexes=[arm])


def _limb_vision_models(foveation, limbs=("right_arm", "left_leg"), front="luminance", hidden=(16, 8)):
    """Untrained limb vision networks of the foveation networks' retina (the tests need their
    outputs' path, not their accuracy), with what training records: eye, complex, validation MSE."""
    import torch

    from biolab.nets import ScaledNet, VisionDNN

    attrs = foveation.meta["dataset_attrs"]
    layout = {"name": attrs["layout"], "params": attrs["layout_params"], "seed": attrs["seeds"]["retina"]}
    features = foveation.net.config["in_features"]
    models = []
    for k, (complex, eye) in enumerate((c, e) for c in limbs for e in ("left", "right")):
        net = VisionDNN(features, 3, hidden=list(hidden), seed=k)
        model = ScaledNet(net, torch.full((features,), 0.05), torch.full((features,), 0.05), torch.zeros(3),
                          torch.full((3,), 0.1), front=front).eval()
        model.meta = {"eye": eye, "best": {"val_mse": 0.01 * (k + 1)},
                      "dataset_attrs": {"format": "biolab.limb/1", "complex": complex, "layout": layout}}
        models.append(model)
    return models


def test_limb_vision_dnns_run_beside_the_foveation_stack_and_join_the_tracker(body, tiny_models, monkeypatch):
    """``limb_vision=``: the limb vision networks (another front) run in an int8 stack of their
    own, in a worker thread beside the frame's physics steps (``limb_vision_lag``), and give each
    limb's discrepancy as their float stack does, within the rounding; the configuration names
    them; the tracker takes a limb's estimate (end effector minus it, scaled by the networks'
    validation error) only while the ball it predicts is near that end effector, one frame
    later at its own frame's time and end effector; perfect eyes and another retina are refused,
    other hidden widths run; the deferred networks run in one worker thread kept between frames."""
    from biolab.cannon.perception import BallTracker, DeferredLimbs
    from types import SimpleNamespace

    from biolab.cannon import CannonLoop, Foveation
    from biolab.cannon.loop import LIMB_VISION_RANGE_M
    from biolab.eval import LimbVision
    from biolab.train import load_model

    left, right = (load_model(p) for p in tiny_models)
    vision = LimbVision(_limb_vision_models(left))
    loop = CannonLoop(left, right, seed=2, body=body, vision_hz=25, limb_vision=vision)
    assert loop.config["limb_vision"] == ["left_leg (left)", "left_leg (right)", "right_arm (left)", "right_arm (right)"]
    assert loop.limb_scales == pytest.approx({"right_arm": np.mean(np.sqrt([0.01, 0.02])),
                                              "left_leg": np.mean(np.sqrt([0.03, 0.04]))})
    assert loop.limb_vision_lag and loop.config["limb_vision_lag"]
    seen, see = [], loop.foveation.see
    monkeypatch.setattr(loop.foveation, "see", lambda onv, **kw: seen.append((onv, see(onv, **kw))) or seen[-1][1])
    added, add_points = [], BallTracker.add_points
    monkeypatch.setattr(BallTracker, "add_points", lambda self, t, p, sc: added.append((t, np.array(p))) or add_points(self, t, p, sc))
    result = loop.shoot(0)
    assert len(seen) == len(result.frames) > 5
    assert all(isinstance(out[1], DeferredLimbs) for _, out in seen)
    assert not added        # these tiny eyes are never sure of the flight: the gate's own test follows
    seen = [(onv, (out[0], out[1].result())) for onv, out in seen]
    stacked = np.array([[out[1][c] for c in ("right_arm", "left_leg")] for _, out in seen])
    alone = np.array([[vision.estimate(onv[0], onv[1])[c] for c in ("right_arm", "left_leg")] for onv, _ in seen])
    spread = alone.std(axis=0)
    assert (spread > 0).all() and np.abs(stacked - alone).max(axis=0).max() < 0.1 * spread.min()
    # the foveation networks' outputs are what they are without the limb vision networks beside them
    plain = Foveation(left, right)
    np.testing.assert_allclose([out[0] for _, out in seen], [plain(onv) for onv, _ in seen], rtol=0, atol=1e-5)
    # the gate: the hand's estimate is taken with the ball predicted 10 cm from it, the foot's is not
    loop.ready()
    d = body.data
    hand = d.site_xpos[body.group("right_arm").end_effector_site].copy()
    tracker = SimpleNamespace(ready=True, predict=lambda times: (hand + [0.1, 0.0, 0.0])[None])
    flight = SimpleNamespace(tracker=tracker, ball=body.cannon.balls[0])
    estimate = {"right_arm": np.array([0.02, -0.01, 0.0]), "left_leg": np.array([0.0, 0.0, 0.3])}
    points, scales, errors = loop._limb_cues(flight, 0.0, estimate)
    np.testing.assert_allclose(points, [hand - estimate["right_arm"]])
    ball = d.xpos[body.cannon.balls[0].body]
    assert scales.tolist() == [loop.limb_scales["right_arm"]]
    assert errors == {"right_arm": pytest.approx(np.linalg.norm(points[0] - ball), abs=1e-4)}
    foot = d.site_xpos[body.group("left_leg").end_effector_site]
    assert np.linalg.norm(foot - hand) > LIMB_VISION_RANGE_M + 0.1
    assert loop._limb_cues(SimpleNamespace(tracker=SimpleNamespace(ready=False), ball=None), 0.0, estimate)[0] is None
    # the run's summary: the cues' errors, per limb, and the tracker's own error at their frames
    from biolab.cannon.run import _limb_vision

    frame = lambda errors, limbs, track: SimpleNamespace(limb_cue_errors=errors, limb_cues=limbs, track_error=track)  # noqa: E731
    shots = [SimpleNamespace(frames=[frame((0.1, 0.3), ("right_arm", "left_leg"), 0.01), frame((), (), 0.5)]),
             SimpleNamespace(frames=[frame((0.2,), ("right_arm",), 0.03)])]
    assert _limb_vision(shots) == {
        "limb_vision_cues": 3, "limb_vision_error_m_median": pytest.approx(0.2),
        "limb_vision_error_m_p95": pytest.approx(0.29), "limb_vision_track_error_m_median": pytest.approx(0.02),
        "limb_vision_by_limb": {"left_leg": {"cues": 1, "error_m_median": 0.3},
                                "right_arm": {"cues": 2, "error_m_median": pytest.approx(0.15)}}}
    assert _limb_vision(shots[:0]) == {}
    with pytest.raises(BiolabError, match="not perfect eyes"):
        CannonLoop(None, None, body=body, limb_vision=vision)
    other = _limb_vision_models(left, limbs=("right_arm",))
    other[0].meta["dataset_attrs"]["layout"] = {"name": "noisy_log_polar", "params": {}, "seed": 0}
    with pytest.raises(BiolabError, match="another retina"):
        CannonLoop(left, right, body=body, limb_vision=LimbVision(other))
    # in a stack of their own, int8 or float32: any widths, deferred or not, the same estimates
    narrow = LimbVision(_limb_vision_models(left, hidden=(16,)))
    for int8 in (True, False):
        fov = Foveation(left, right, int8=int8, limb_vision=narrow)
        _, cues = fov.see(seen[0][0])
        assert sorted(cues) == ["left_leg", "right_arm"] and all(v.shape == (3,) for v in cues.values())
        _, later = fov.see(seen[0][0], defer=True)
        assert all(np.array_equal(later.result()[c], cues[c]) for c in cues)
    # deferred: one worker thread for every frame, its torch on one thread, the caller's count
    # restored by result(); a failure in the worker is raised in the caller
    import threading

    import torch

    fov, where = Foveation(left, right, limb_vision=narrow), []
    limbs = fov._limbs
    # the thread objects themselves (kept alive here: identities of threads come and gone are reused)
    monkeypatch.setattr(fov, "_limbs", lambda x: where.append((threading.current_thread(), torch.get_num_threads())) or limbs(x))
    before = torch.get_num_threads()
    for _ in range(3):
        fov.see(seen[0][0], defer=True)[1].result()
        assert torch.get_num_threads() == before
    assert len({w for w, _ in where}) == 1 and where[0][0] is not threading.current_thread() and all(n == 1 for _, n in where)
    monkeypatch.setattr(fov, "_limbs", lambda x: 1 / 0)
    with pytest.raises(ZeroDivisionError):
        fov.see(seen[0][0], defer=True)[1].result()
    assert torch.get_num_threads() == before


def test_lagged_limb_vision_cues_reach_the_tracker_a_frame_later_at_their_own_time(body, tiny_models, monkeypatch):
    """``limb_vision_lag``: a frame's limb vision estimates reach the tracker during the next
    frame, stamped with their own frame's time and made from that frame's end effectors (the
    networks ran beside its physics steps); without the lag, within their own frame. The eyes are
    made perfect (the foveation stack's outputs replaced by the exact rotations) so that the
    tracker is sure of the flight and takes the cues; every estimate is taken (the gate's range
    widened)."""
    import torch

    from biolab.cannon import CannonLoop
    from biolab.cannon.perception import BallTracker, OracleFoveation
    from biolab.eval import LimbVision
    from biolab.train import load_model

    left, right = (load_model(p) for p in tiny_models)
    vision = LimbVision(_limb_vision_models(left))
    monkeypatch.setattr("biolab.cannon.loop.LIMB_VISION_RANGE_M", 100.0)
    events, add, add_points = [], BallTracker.add, BallTracker.add_points

    def adding(self, t, *args, **kwargs):
        hit = add(self, t, *args, **kwargs)
        events.append(("frame", t))
        return hit

    monkeypatch.setattr(BallTracker, "add", adding)
    monkeypatch.setattr(BallTracker, "add_points", lambda self, t, p, sc: events.append(("cues", t)) or add_points(self, t, p, sc))
    oracle = OracleFoveation(body)
    for lag in (True, False):
        events.clear()
        loop = CannonLoop(left, right, seed=2, body=body, vision_hz=25, limb_vision=vision, limb_vision_lag=lag)
        loop.foveation.stack = lambda x: [torch.from_numpy(d[None]) for d in oracle(None)]
        loop.shoot(0)
        frames = [t for kind, t in events if kind == "frame"]
        cues = [(i, t) for i, (kind, t) in enumerate(events) if kind == "cues"]
        assert len(cues) > 3, lag
        for i, t in cues:
            before = [u for kind, u in events[:i] if kind == "frame"]
            after = [u for kind, u in events[i:] if kind == "frame"]
            # lagged: frame t was added, and its cues come before the next frame's; else inside frame t
            assert (before[-1] == t and after[0] > t) if lag else after[0] == t, (lag, t)
        assert sorted(set(frames)) == frames


def test_the_shipped_motor_networks_fit_this_body_and_drive_the_cannon_by_default(tmp_path, body, tiny_models):
    """``models/motor`` holds a voluntary and a reflex DNN per complex, each pair trained together on
    this body's muscles; ``cannon_run`` gives them every complex it is not given a network for
    (``motor="networks"``, the default), the teachers with ``motor="teachers"``; a file trained on
    other muscles is refused in one line."""
    from biolab.cannon import CannonLoop, networks_online
    from biolab.cannon.cli import cannon_run
    from biolab.cannon.models import MOTOR_COMPLEXES, shipped_motor_models
    from biolab.train import load_model
    from biolab.train.model_file import trained_for

    paths = shipped_motor_models()
    assert tuple(paths) == MOTOR_COMPLEXES
    models = {c: tuple(load_model(p) for p in pair) for c, pair in paths.items()}
    for c, (voluntary, reflex) in models.items():
        assert trained_for(voluntary) == ("voluntary", c) and trained_for(reflex) == ("reflex", c)
        assert reflex.meta["config"]["base_model_digest"] == voluntary.digest
    loop = CannonLoop(None, None, body=body, neck=models["neck"][0], limbs=[models[c][0] for c in MOTOR_COMPLEXES[1:]],
                      reflexes=[m[1] for m in models.values()])
    assert networks_online(loop.config)["paper_dnns"] == 10
    other = load_model(paths["left_arm"][0])
    other.meta["dataset_attrs"]["muscles"][3] = "SUPSP_x"
    with pytest.raises(BiolabError, match="trained on another body's left_arm muscles \\(SUPSP_x where this body has SUPSP_l\\)"):
        CannonLoop(None, None, body=body, limbs=[other])
    with pytest.raises(BiolabError, match="missing"):
        shipped_motor_models(tmp_path)
    # cannon_run: the shipped networks where none is given, the teachers on request
    report = cannon_run(tmp_path / "nets", 1, *tiny_models, video=(), progress=False,
                        reflexes=[paths["left_arm"][1]])        # a complex given its reflex alone
    assert report.summary()["networks_online"]["paper_dnns"] == 12
    config = json.loads((tmp_path / "nets" / "config.json").read_text())
    assert sorted(config["reflexes"]) == sorted(MOTOR_COMPLEXES) and config["neck"] == "voluntary DNN"
    assert len(config["models"]) == 12 and len(set(config["models"])) == 12
    report = cannon_run(tmp_path / "teachers", 1, *tiny_models, video=(), progress=False, motor="teachers")
    assert report.summary()["networks_online"] == {"foveation": 2, "limb_vision": 0, "voluntary": 0, "reflex": 0,
                                                   "coordination": 0, "paper_dnns": 2}
    with pytest.raises(BiolabError, match="--motor 'none' is not one of networks, teachers"):
        cannon_run(tmp_path / "x", 1, *tiny_models, motor="none")


def test_limb_frames_record_the_loops_frames_near_each_limb_and_resume(tmp_path, body):
    """``run_cannon(limb_frames=...)``: every vision frame with the ball within the radius of a
    limb's end effector becomes a ``biolab.limb/1`` sample of that limb (labels against MuJoCo's
    kinematics from the stored qpos), a resumed run adds only the new shots' frames, another loop
    configuration is refused, and the data trains (and fine-tunes) a limb vision network."""
    import mujoco
    import zarr

    from biolab.body.groups import LIMBS
    from biolab.cannon import CannonLoop
    from biolab.cannon.run import run_cannon
    from biolab.data.limb_frames import RADIUS_M
    from biolab.train import LimbData, fit

    loop = CannonLoop(None, None, seed=0, body=body)
    frames = tmp_path / "frames"
    first = run_cannon(loop, 2, tmp_path / "run", progress=False, limb_frames=frames)
    groups = {name: zarr.open_group(str(frames / name), mode="r") for name in LIMBS}
    assert all(g.attrs["shots"] == 2 and g.attrs["source"] == "cannon" for g in groups.values())
    counts = {name: int(g.attrs["n"]) for name, g in groups.items()}
    aimed = first.results[0].aim
    assert counts[aimed] >= 3, counts              # the ball comes near the limb it was aimed at
    m, d = body.model, body.data
    for name, g in groups.items():
        for i in range(counts[name]):
            d.qpos[:] = g["qpos"][i]
            mujoco.mj_forward(m, d)
            effector = d.site_xpos[body.group(name).end_effector_site]
            np.testing.assert_allclose(g["effector"][i], effector, atol=1e-6)
            np.testing.assert_allclose(g["label"][i], g["effector"][i] - g["target"][i], atol=1e-6)
            assert np.linalg.norm(g["label"][i]) <= RADIUS_M + 1e-6
            assert (g["onv"][i] > 0).any(axis=1).all()       # both eyes saw something
    before = {name: np.asarray(g["label"][:counts[name]]) for name, g in groups.items()}
    run_cannon(loop, 3, tmp_path / "run", progress=False, limb_frames=frames)   # resumed: shot 2 only
    for name in LIMBS:
        g = zarr.open_group(str(frames / name), mode="r")
        assert g.attrs["shots"] == 3 and g.attrs["n"] >= counts[name]
        np.testing.assert_array_equal(g["label"][:counts[name]], before[name])
    other = CannonLoop(None, None, seed=1, body=body)
    with pytest.raises(BiolabError, match="holds a dataset made with"):
        run_cannon(other, 1, tmp_path / "other", progress=False, limb_frames=frames)
    data = LimbData(frames / aimed, "right")
    assert data.num_features == 3 * 3600 and data.n == int(zarr.open_group(str(frames / aimed)).attrs["n"])
    start = fit(frames / aimed, tmp_path / "net", eye="right", net=dict(hidden=[8]), epochs=1, progress=False,
                front="luminance")
    fit(frames / aimed, tmp_path / "tuned", eye="right", epochs=1, progress=False, init_model=start)
