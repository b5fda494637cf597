"""Eye geometry: frames, gaze angles, the inverted pinhole image, chief rays and pose errors.

Oracles used: closed-form rotations and gaze vectors computed here with numpy, the analytic
pinhole geometry (rays through the eye's centre, image point opposite the object), and renders of
a single emitting sphere whose excited photoreceptors are compared with the layout's own
``xy``/eccentricities. The paper's Fig. 6 is the reference for the image's orientation: drawn as
seen from behind the eye (the picture's right = the eye's right = -x), a sphere low and to the
eye's right lands upper-left, i.e. at retina x > 0, y > 0.
"""

from __future__ import annotations

import numpy as np
import pytest

import biolab
from biolab.eye import (EYE_RADIUS_MM, FIELD_OF_VIEW_DEG, INTERPUPILLARY_M, gaze_direction, poses,
                        rotation, rotations)


def _glowing_sphere(center, radius) -> dict:
    # An emitting sphere in a black world: a photoreceptor is excited iff its ray meets it.
    return {"type": "scene", "integrator": {"type": "direct"},
            "ball": {"type": "sphere", "center": list(map(float, center)), "radius": float(radius),
                     "emitter": {"type": "area", "radiance": {"type": "rgb", "value": [1.0, 1.0, 1.0]}}}}


def _angle(d, g):
    # atan2 of |d × g| and d·g keeps its precision near 0°, where arccos loses it.
    return np.arctan2(np.linalg.norm(np.cross(d, g), axis=-1), d @ g)


def _excited(onv, view=0):
    return onv.colors(view).max(axis=1) > 0


def test_pinhole_inverts_the_image(rgb):
    # Low (-y) and to the eye's right (-x): the image lands at retina x > 0, y > 0 (Fig. 6).
    eye = biolab.Eye(side="left")
    onv = biolab.render_onv(_glowing_sphere((-0.3, -0.3, 1.0), 0.15), [eye], spp=1)
    on = _excited(onv)
    xy = eye.retina.xy
    assert on.sum() > 30
    assert np.all(xy[on, 0] > 0) and np.all(xy[on, 1] > 0)
    # The image sits opposite the object's direction: polar angle of (-x, -y) + 180°.
    polar = np.degrees(np.arctan2(xy[on, 1], xy[on, 0]))
    assert abs(np.median(polar) - 45) < 5
    # and at the object's eccentricity.
    ecc = np.degrees(np.arccos(1.0 / np.linalg.norm([-0.3, -0.3, 1.0])))
    assert abs(np.median(eye.retina.eccentricity_deg[on]) - ecc) < 2


def test_sphere_on_axis_lands_on_fovea(rgb):
    eye = biolab.Eye(side="right", position=(-0.0315, 0, 0))
    d, r = 1.0, 0.03
    onv = biolab.render_onv(_glowing_sphere((-0.0315, 0, d), r), [eye], spp=1)
    on = _excited(onv)
    ecc = eye.retina.eccentricity
    assert on.sum() > 50
    # Exactly the most central photoreceptors: within the sphere's angular radius, none outside.
    alpha = np.arcsin(r / d)
    band = np.abs(ecc - alpha) < 1e-5  # float32's to decide
    np.testing.assert_array_equal(on[~band], ecc[~band] < alpha)
    assert ecc[on].max() < ecc[~on].min() + 2e-5
    # Centred on the fovea: the centroid is a small fraction of the disc's radius.
    radius_mm = EYE_RADIUS_MM * alpha
    assert np.linalg.norm(eye.retina.xy[on].mean(axis=0)) < 0.1 * radius_mm


def test_angles_to_foveates_off_axis_targets(rgb):
    head = np.eye(4)
    head[:3, :3] = rotation(30.0, -15.0)  # a turned head: angles_to must undo it
    head[:3, 3] = (0.1, 0.2, -0.1)
    targets = [(0.4, 0.2, 0.8), (-0.5, -0.3, 0.6), (0.1, 0.6, 0.5), (-0.2, 0.05, 1.5)]
    r = 0.01
    for head_m in (None, head):
        for target in targets:
            eye = biolab.Eye(side="left", position=(0.0315, 0, 0), head=head_m)
            if head_m is not None:
                target = tuple((head_m @ np.append(target, 1.0))[:3])
            turned = eye.looking_at(target)
            assert (turned.theta, turned.phi) == pytest.approx(eye.angles_to(target))
            # The gaze now points at the target ...
            centre = turned.to_world()[:3, 3]
            to_target = np.asarray(target) - centre
            np.testing.assert_allclose(turned.gaze, to_target / np.linalg.norm(to_target), atol=1e-12)
            # ... and the rendered image of a small sphere there is on the fovea.
            onv = biolab.render_onv(_glowing_sphere(target, r), [turned], spp=1)
            on = _excited(onv)
            ecc = turned.retina.eccentricity
            alpha = np.arcsin(r / np.linalg.norm(to_target))
            assert on.sum() > 3
            assert ecc[on].max() < alpha + 1e-5
            assert np.all(on[ecc < alpha - 1e-5])
            # Before turning, the target was elsewhere (these targets are off-axis).
            before = _excited(biolab.render_onv(_glowing_sphere(target, r), [eye], spp=1))
            assert not before[np.argsort(ecc)[:3]].any()


@pytest.mark.parametrize("theta,phi", [(0, 0), (10, 0), (0, 10), (-35, 20), (120, -60), (-170, 80), (180, 0)])
def test_gaze_rotation_and_angles_agree(theta, phi):
    R = rotation(theta, phi)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    g = gaze_direction(theta, phi)
    np.testing.assert_allclose(R @ [0, 0, 1], g, atol=1e-12)
    # Closed form of the module docstring.
    t, p = np.radians(theta), np.radians(phi)
    np.testing.assert_allclose(g, [np.sin(t) * np.cos(p), np.sin(p), np.cos(t) * np.cos(p)], atol=1e-12)
    th, ph = biolab.gaze_angles(g)
    np.testing.assert_allclose(gaze_direction(th, ph), g, atol=1e-12)
    if abs(phi) < 90 and abs(theta) < 180:
        assert (th, ph) == pytest.approx((theta, phi), abs=1e-9)
    # The eye's up vector stays in the vertical plane of the gaze (no torsion about the axis).
    up = R @ [0, 1, 0]
    assert np.dot(np.cross(g, [0, 1, 0]), up) == pytest.approx(0, abs=1e-12)
    eye = biolab.Eye(theta=theta, phi=phi, position=(0.01, 0.02, 0.03))
    np.testing.assert_allclose(eye.gaze, g, atol=1e-12)
    np.testing.assert_allclose(eye.to_world()[:3, 3], (0.01, 0.02, 0.03))


def test_batch_poses_match_elementary_rotations_and_eyes():
    rng = np.random.default_rng(0)
    theta, phi = rng.uniform(-180, 180, 50), rng.uniform(-89, 89, 50)
    pos = rng.normal(0, 0.1, (50, 3))
    head = np.eye(4)
    head[:3, :3] = rotation(30, 10)
    head[:3, 3] = (0.1, 1.2, -0.3)
    for i in range(50):
        t, p = np.radians(theta[i]), np.radians(phi[i])
        ry = np.array([[np.cos(t), 0, np.sin(t)], [0, 1, 0], [-np.sin(t), 0, np.cos(t)]])
        rx_minus_phi = np.array([[1, 0, 0], [0, np.cos(p), np.sin(p)], [0, -np.sin(p), np.cos(p)]])
        np.testing.assert_allclose(rotations(theta, phi)[i], ry @ rx_minus_phi, atol=1e-12)
    eyes = [biolab.Eye(theta=t, phi=p, position=tuple(x), head=head) for t, p, x in zip(theta, phi, pos)]
    np.testing.assert_allclose(poses(pos, theta, phi, head), np.stack([e.to_world() for e in eyes]), atol=1e-12)


def test_render_array_is_render_without_the_metadata(rgb):
    eyes = [biolab.Eye(side="left", theta=10, phi=-5), biolab.Eye(side="right", theta=-20, phi=15)]
    moved = [e.rotated(e.theta + 7, e.phi - 3) for e in eyes]
    renderer = biolab.RetinaRenderer("foveation", eyes, spp=2)
    fast = renderer.render_array(np.stack([e.to_world() for e in moved]), seed=3)
    np.testing.assert_array_equal(fast, biolab.RetinaRenderer("foveation", moved, spp=2).render(seed=3).onv)
    # A later render() poses the views from the renderer's own eyes again.
    np.testing.assert_array_equal(renderer.render(seed=3).onv,
                                  biolab.RetinaRenderer("foveation", eyes, spp=2).render(seed=3).onv)


def test_a_ctrl_c_inside_mitsubas_render_comes_back_as_an_interrupt(rgb, monkeypatch):
    # the renderer must hand Dr.Jit's wrapped Ctrl-C back as KeyboardInterrupt, or the CLI's
    # resume message is lost to a traceback
    import mitsuba as mi
    from conftest import interrupted_inside_drjit

    renderer = biolab.RetinaRenderer("foveation", [biolab.Eye(side="left")], spp=1)
    monkeypatch.setattr(mi, "render", interrupted_inside_drjit)
    with pytest.raises(KeyboardInterrupt):
        renderer.render(seed=0)

    def failing(*args, **kwargs):
        raise RuntimeError("a real failure")

    monkeypatch.setattr(mi, "render", failing)
    with pytest.raises(RuntimeError, match="a real failure"):
        renderer.render(seed=0)

def test_angle_signs():
    # θ > 0 turns the gaze towards +x (the eye's left), φ > 0 raises it.
    assert gaze_direction(10, 0)[0] > 0 and gaze_direction(-10, 0)[0] < 0
    assert gaze_direction(0, 10)[1] > 0
    # +x is the eye's left: in the camera frame, x = up × gaze.
    R = rotation(25, -10)
    np.testing.assert_allclose(R[:, 0], np.cross(R[:, 1], R[:, 2]), atol=1e-12)
    with pytest.raises(biolab.BiolabError):
        biolab.gaze_angles((0, 0, 0))


@pytest.fixture(scope="module")
def chief(rgb_module):
    eyes = [biolab.Eye(side="left", position=(0.0315, 0.01, -0.02), theta=20, phi=-15),
            biolab.Eye(side="right", position=(-0.0315, 0.01, -0.02), theta=-5, phi=30)]
    renderer = biolab.RetinaRenderer({"type": "scene"}, eyes, spp=1)
    return eyes, renderer.chief_rays()


def test_chief_rays_leave_the_retina_through_the_pinhole(chief):
    eyes, (origins, directions) = chief
    for eye, o, d in zip(eyes, origins, directions):
        c = np.asarray(eye.position)
        # Origins on the 12 mm sphere around the eye's centre (world frame, metres) ...
        np.testing.assert_allclose(np.linalg.norm(o - c, axis=1), EYE_RADIUS_MM * 1e-3, rtol=1e-6)
        # ... behind it (the retina is the back of the eye) ...
        assert np.all((o - c) @ eye.gaze < 0)
        # ... unit directions whose lines pass through the centre, going forwards.
        np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1, atol=1e-6)
        along = np.sum((c - o) * d, axis=1)
        np.testing.assert_allclose(along, EYE_RADIUS_MM * 1e-3, rtol=1e-5)
        miss = np.linalg.norm((c - o) - along[:, None] * d, axis=1)
        assert miss.max() < 1e-8  # metres
        # They are the layout's points seen through the centre, in the eye's pose.
        p = eye.retina.points() @ eye.to_world()[:3, :3].T
        np.testing.assert_allclose(o, c + 1e-3 * p, atol=1e-8)
        np.testing.assert_allclose(d, -p / np.linalg.norm(p, axis=1, keepdims=True), atol=1e-6)


def test_field_of_view(chief):
    eyes, (_, directions) = chief
    half = FIELD_OF_VIEW_DEG / 2  # 83.75°
    for eye, d in zip(eyes, directions):
        angle = np.degrees(_angle(d, eye.gaze))
        # The angle from the gaze is the retinal eccentricity (pinhole at the centre) ...
        np.testing.assert_allclose(angle, eye.retina.eccentricity_deg, atol=2e-4)
        # ... so the field reaches half the paper's 167.5°, plus the layout noise
        # (σ = 50 µm ≈ 0.24° on the outermost ring of 90 photoreceptors: a few σ at most).
        assert half - 0.05 < angle.max() < half + 1.5
        assert np.mean(angle > half - 1.0) > 0.02
    # Without noise the outer ring is exactly at 83.75°.
    exact = biolab.make_layout("log_polar").eccentricity_deg.max()
    assert exact == pytest.approx(half, abs=1e-9)


def test_binocular_ipd():
    left, right = biolab.Binocular()
    assert (left.side, right.side) == ("left", "right")
    np.testing.assert_allclose(np.subtract(left.position, right.position), (INTERPUPILLARY_M, 0, 0))
    assert INTERPUPILLARY_M == pytest.approx(0.063)
    assert left.position[0] > 0  # +x is the head's left
    left, right = biolab.Binocular(center=(0.0, 1.6, 0.1), seed=4)
    np.testing.assert_allclose(left.position, (0.0315, 1.6, 0.1))
    np.testing.assert_allclose(right.position, (-0.0315, 1.6, 0.1))
    # Same seed, different retinas: each eye draws from its own generator.
    assert not np.allclose(left.retina.xy, right.retina.xy)


@pytest.mark.parametrize("kwargs,needle", [
    (dict(theta=500), "theta=500"),
    (dict(phi=100), "phi=100"),
    (dict(theta=float("nan")), "theta=nan"),
    (dict(position=(0.0, float("nan"), 0.0)), "position"),
    (dict(position=(1.0, 2.0)), "position"),
    (dict(head=np.eye(3)), "4x4"),
])
def test_impossible_poses_raise_one_line_errors(kwargs, needle):
    with pytest.raises(biolab.BiolabError) as info:
        biolab.Eye(**kwargs)
    msg = str(info.value)
    assert "\n" not in msg and needle in msg, msg
    eye = biolab.Eye()
    with pytest.raises(biolab.BiolabError, match="phi"):
        eye.rotated(phi=-91)
    with pytest.raises(biolab.BiolabError, match="position"):
        eye.moved((0, 0, float("inf")))
