"""The ``retina`` Mitsuba sensor and :class:`biolab.RetinaRenderer` against independent oracles.

Oracles used:

* **Mitsuba's own ``radiancemeter``** traced along each photoreceptor's chief ray: the
  photoreceptor values must agree with it within Monte Carlo noise (a per-receptor z-test whose
  variances come from Mitsuba's ``moment`` integrator, i.e. per-sample second moments, with a
  Šidák-corrected significance level as in Mitsuba's own render tests).
* **Closed forms**: a constant environment of radiance L reads L everywhere; an opaque black
  sphere in front of it reads 0 exactly on the rays that meet it, decided by a numpy ray-sphere
  intersection of rays rebuilt from the layout and the eye pose (not from the sensor).
* **Dr.Jit's kernel history**: new poses and moved objects reuse the compiled kernels.
* **The Python API itself** for the XML path: ``<sensor type="retina">`` must give the same image.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from scipy.stats import norm

import biolab
from conftest import constant_env, ray_sphere_hits

# Significance of each scene's whole family of z-tests (Šidák-corrected per comparison).
ALPHA = 0.01
SPP_RETINA = 256
SPP_METER = 1024  # one pixel: cheap, so the oracle side's noise is the smaller one


def _colourful_scene() -> dict:
    """Two coloured diffuse spheres before a checkerboard, a point light and a visible sky."""
    import mitsuba as mi

    T = mi.ScalarTransform4f
    rgb = lambda *v: {"type": "rgb", "value": list(v)}
    return {
        "type": "scene",
        "integrator": {"type": "direct"},
        "red": {"type": "sphere", "center": [0.08, 0.0, 0.6], "radius": 0.07,
                "bsdf": {"type": "diffuse", "reflectance": rgb(0.8, 0.1, 0.1)}},
        "blue": {"type": "sphere", "center": [-0.06, 0.05, 0.7], "radius": 0.06,
                 "bsdf": {"type": "diffuse", "reflectance": rgb(0.1, 0.2, 0.9)}},
        # A rectangle's front faces +z; turned by 180° it faces the eyes (diffuse is one-sided).
        "board": {"type": "rectangle", "to_world": T().translate([0, 0, 0.9]).rotate([0, 1, 0], 180).scale(0.3),
                  "bsdf": {"type": "diffuse", "reflectance": {
                      "type": "checkerboard", "color0": rgb(0.9, 0.8, 0.1), "color1": rgb(0.1, 0.6, 0.3),
                      "to_uv": T().scale([6, 6, 1])}}},
        "light": {"type": "point", "position": [0.3, 0.4, 0.0], "intensity": rgb(2.0, 2.0, 2.0)},
        "env": constant_env([0.2, 0.25, 0.3]),
    }


def _pick_receptors(scene, o, d, rng, n_hit=34, n_miss=6, eps=1e-3):
    """Receptors whose chief ray hits geometry (mostly) or escapes, away from silhouettes.

    A receptor whose ray, tilted by ``eps`` rad in four directions, meets a different shape (or
    none) sits on a silhouette, where float32 differences between two ray generators flip the
    hit; those are left out. This only selects receptors: the values come from the renders.
    """
    import mitsuba as mi

    cast = lambda dirs: scene.ray_intersect(mi.Ray3f(mi.Point3f(*o.T), mi.Vector3f(*dirs.T)))
    si0 = cast(d)
    helper = np.where(np.abs(d[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
    e1 = np.cross(d, helper)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(d, e1)
    stable = np.ones(len(d), bool)
    for e in (e1, -e1, e2, -e2):
        tilted = d + eps * e
        stable &= (cast(tilted / np.linalg.norm(tilted, axis=1, keepdims=True)).shape == si0.shape).numpy()
    valid = si0.is_valid().numpy()
    hits, misses = np.flatnonzero(valid & stable), np.flatnonzero(~valid & stable)
    assert len(hits) >= n_hit and len(misses) >= n_miss, (len(hits), len(misses))
    return (np.sort(rng.choice(hits, n_hit, replace=False)),
            np.sort(rng.choice(misses, n_miss, replace=False)))


def _xyz_moments(img):
    """(mean XYZ, per-sample variance of XYZ) from a ``moment`` render's AOV channels."""
    # Channel layout: the nested RGB, then the moment AOVs nested.X/Y/Z and m2_nested.X/Y/Z.
    assert img.shape[-1] == 9, img.shape
    mean = img[..., 3:6].astype(np.float64)
    return mean, np.maximum(img[..., 6:9] - mean**2, 0.0)


SCENES = {
    # scene, the point the eye foveates (so that many photoreceptors see the objects)
    "foveation": ("foveation", (-0.2, -0.15, 1.0)),
    "reaching": ("reaching", (0.1, -0.2, 0.55)),
    "colourful": (_colourful_scene, (0.0, 0.0, 0.7)),
}


@pytest.mark.parametrize("name", list(SCENES))
def test_matches_radiancemeter_along_chief_rays(rgb, name):
    import mitsuba as mi

    source, target = SCENES[name]
    scene = biolab.load_scene(source() if callable(source) else source)
    eye = biolab.Eye(side="left", position=(0.0315, 0, 0)).looking_at(target)
    renderer = biolab.RetinaRenderer(scene, [eye], spp=SPP_RETINA)
    onv = renderer.render(seed=7)
    # The same estimator wrapped by the moment integrator gives per-sample second moments; its
    # RGB channels must be the ONV itself, so the z-test below is about the ONV.
    moment = mi.load_dict({"type": "moment", "nested": scene.integrator()})
    img = np.asarray(mi.render(scene, sensor=renderer.sensor, integrator=moment, spp=SPP_RETINA, seed=7))[0]
    np.testing.assert_allclose(img[:, :3], onv.colors(0), rtol=1e-5, atol=1e-6)

    hits, misses = _pick_receptors(scene, onv.origins[0], onv.directions[0], np.random.default_rng(0))
    idx = np.concatenate([hits, misses])
    meter = []
    for i in idx:
        sensor = mi.load_dict({
            "type": "radiancemeter", "origin": onv.origins[0, i].tolist(),
            "direction": onv.directions[0, i].tolist(),
            "film": {"type": "hdrfilm", "width": 1, "height": 1, "rfilter": {"type": "box"},
                     "pixel_format": "rgb"},
            "sampler": {"type": "independent", "sample_count": SPP_METER}})
        meter.append(np.asarray(mi.render(scene, sensor=sensor, integrator=moment, spp=SPP_METER, seed=11)).reshape(-1))
    meter = np.array(meter)

    mx, vx = _xyz_moments(img[idx])
    my, vy = _xyz_moments(meter)
    # A floor of float32 accumulation error (1e-6 relative) for rays with no variance at all
    # (misses, or a sky seen directly), which must then agree to that precision.
    floor = (1e-6 * (1 + np.abs(mx))) ** 2
    z = (mx - my) / np.sqrt(vx / SPP_RETINA + vy / SPP_METER + floor)
    crit = norm.isf((1 - (1 - ALPHA) ** (1 / z.size)) / 2)
    bad = np.argwhere(np.abs(z) > crit)
    assert len(bad) == 0, (f"{name}: {len(bad)} of {z.size} comparisons beyond |z|={crit:.2f}: receptors "
                           f"{idx[bad[:, 0]].tolist()}, z={z[tuple(bad.T)].round(1).tolist()}")
    # The hits carry real signal and noise: the test has power. Pairing each hit with another
    # hit's meter reading must fail the same test often.
    assert (vx[: len(hits)].max(axis=1) > 0).mean() > 0.5
    perm = np.roll(np.arange(len(hits)), 1)
    z_wrong = (mx[: len(hits)] - my[perm]) / np.sqrt(vx[: len(hits)] / SPP_RETINA + vy[perm] / SPP_METER + floor[: len(hits)])
    assert (np.abs(z_wrong).max(axis=1) > crit).mean() > 0.3


LAYOUTS = ("noisy_log_polar", "uniform", "cone_density")


def _views(**extra):
    # Every layout for both eyes (3600 photoreceptors each), in one batch, in assorted poses.
    rng = np.random.default_rng(5)
    eyes = []
    for layout in LAYOUTS:
        for left, side in ((1, "left"), (-1, "right")):
            eyes.append(biolab.Eye(side=side, position=(left * 0.0315, 0.01, -0.02), layout=layout,
                                   theta=rng.uniform(-60, 60), phi=rng.uniform(-40, 40), seed=2, **extra))
    return eyes


@pytest.mark.parametrize("integrator", ["direct", "path"])
def test_constant_environment_reads_its_radiance(rgb, integrator):
    L = np.array([0.2, 0.5, 0.9])
    scene = {"type": "scene", "integrator": {"type": integrator}, "env": constant_env(L)}
    onv = biolab.render_onv(scene, _views(), spp=2, seed=1)
    assert onv.onv.shape == (6, 3 * 3600)
    for v in range(len(onv)):
        # Channel-major ONV: R for all receptors, then G, then B.
        np.testing.assert_allclose(onv.onv[v], np.repeat(L, 3600), rtol=1e-5, atol=0)
        np.testing.assert_allclose(onv.colors(v), np.broadcast_to(L, (3600, 3)), rtol=1e-5)


def _independent_chief_rays(eye: biolab.Eye, pupil_z_mm: float = 0.0):
    """World chief rays rebuilt from the layout and the pose alone (metres)."""
    p = eye.retina.points()  # eye frame, mm
    d = np.array([0.0, 0.0, pupil_z_mm]) - p
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    m = eye.to_world()
    return (p * 1e-3) @ m[:3, :3].T + m[:3, 3], d @ m[:3, :3].T


OCCLUDER_C, OCCLUDER_R = np.array([0.05, -0.02, 0.5]), 0.17  # angular radius ≈ 19.7°


def _occluder_render(pupil_z_mm):
    """A black sphere in a white sky, foveated by both eyes of four seeds (eight views, one batch).

    Many views and samples, because cross-talk (a sample traced for one photoreceptor and
    counted in its neighbour) shows only where the two differ, on the disc's edge.
    """
    L = 0.7
    optics = {"optics_params": {"pupil_z_mm": pupil_z_mm}} if pupil_z_mm else {}
    eyes = [biolab.Eye(side=s, position=(x, 0, 0), seed=seed, **optics).looking_at(OCCLUDER_C)
            for seed in range(4) for s, x in (("left", 0.0315), ("right", -0.0315))]
    black = {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.0, 0.0, 0.0]}}
    scene = {"type": "scene", "integrator": {"type": "direct"}, "env": constant_env(L),
             "ball": {"type": "sphere", "center": OCCLUDER_C.tolist(), "radius": OCCLUDER_R, "bsdf": black}}
    return L, eyes, biolab.render_onv(scene, eyes, spp=64, seed=3)


@pytest.fixture(scope="module", params=[0.0, 6.0], ids=["pinhole_at_centre", "pinhole_6mm_forward"])
def occluder(request, rgb_module):
    return (request.param, *_occluder_render(request.param))


def test_occluder_reads_black_exactly_where_rays_meet_it(occluder):
    pupil_z, L, eyes, onv = occluder
    for v, eye in enumerate(eyes):
        o, d = _independent_chief_rays(eye, pupil_z)
        # The sensor's chief rays are these rays (float32).
        np.testing.assert_allclose(onv.origins[v], o, atol=1e-7)
        np.testing.assert_allclose(onv.directions[v], d, atol=1e-6)
        assert np.all(np.linalg.norm(OCCLUDER_C - o, axis=1) > OCCLUDER_R)  # origins outside the sphere
        hit, margin = ray_sphere_hits(o, d, OCCLUDER_C, OCCLUDER_R)
        black = onv.colors(v).max(axis=1) == 0
        keep = np.abs(margin) > 1e-4  # a thin band at the silhouette is float32's to decide
        assert hit[keep].sum() > 200  # a real disc, not a handful of receptors
        np.testing.assert_array_equal(black[keep], hit[keep])
        # atan2 of |d × g| and d·g keeps its precision near the axis, where arccos loses it.
        angle = np.arctan2(np.linalg.norm(np.cross(d, eye.gaze), axis=1), d @ eye.gaze)
        if pupil_z == 0:
            # With the pinhole at the eye's centre every ray runs along a radius through the
            # centre, so a sphere on the axis at distance D is met exactly by the rays within
            # its angular radius asin(r / D) ...
            alpha = np.arcsin(OCCLUDER_R / np.linalg.norm(OCCLUDER_C - np.asarray(eye.position)))
            band = np.abs(angle - alpha) < 1e-4
            np.testing.assert_array_equal(black[~band], angle[~band] < alpha)
            # ... and that angle is the photoreceptor's retinal eccentricity.
            np.testing.assert_allclose(angle, eye.retina.eccentricity, atol=2e-6)
        else:
            # A pinhole in front of the centre makes the rays non-radial (a narrower field),
            # and the ray-sphere oracle above still holds.
            assert np.abs(angle - eye.retina.eccentricity).max() > 0.1


def test_no_cross_talk_between_photoreceptors_or_views(occluder):
    # A pinhole gives each photoreceptor one ray, and the box filter without a sample border
    # keeps every sample in its own pixel: values are L or 0, nothing in between, even at the
    # disc's edge where neighbours differ.
    _, L, eyes, onv = occluder
    for v in range(len(eyes)):
        c = onv.colors(v)
        is_sky = np.all(np.abs(c - L) <= 1e-5 * L, axis=1)
        is_black = np.all(c == 0, axis=1)
        assert (~(is_sky | is_black)).sum() == 0
        assert is_sky.sum() > 0 and is_black.sum() > 0


def _kernels():
    import drjit as dr

    return [k for k in dr.kernel_history() if k["type"] == dr.KernelType.JIT]


def _lit_matches_sphere(onv, centre, radius):
    """Lit receptors (the foveation scene hides its sky) are exactly those meeting the sphere."""
    for v in range(len(onv)):
        hit, margin = ray_sphere_hits(onv.origins[v], onv.directions[v], centre, radius)
        lit = onv.colors(v).max(axis=1) > 0
        keep = np.abs(margin) > 1e-4
        np.testing.assert_array_equal(lit[keep], hit[keep], err_msg=f"view {v}")


@pytest.mark.parametrize("views", [8, 1])
def test_new_poses_and_moved_objects_reuse_the_kernels(rgb, views):
    import drjit as dr

    rng = np.random.default_rng(11)
    pose = lambda: dict(theta=rng.uniform(-30, 30), phi=rng.uniform(-30, 30))
    base = ([biolab.Eye(side=s, position=(x, 0, 0)) for s, x in (("left", 0.0315), ("right", -0.0315))] * 4)[:views]
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    try:
        dr.kernel_history()  # empties the history
        scene = biolab.load_scene("foveation")
        objects = biolab.SceneObjects(scene)
        centre, radius = objects.position("target"), 0.06
        renderer = biolab.RetinaRenderer(scene, [e.rotated(**pose()) for e in base], spp=2)
        first = renderer.render(seed=0)
        seen = {k["hash"] for k in _kernels()}
        assert seen, "kernel history recorded nothing"
        _lit_matches_sphere(first, centre, radius)

        # New poses (half the views foveate the sphere's new place), a moved and resized sphere.
        new_centre, new_radius = np.array([0.15, 0.1, 0.8]), 0.05
        objects.move("target", position=new_centre, radius=new_radius)
        eyes = [e.rotated(**pose()) if i % 2 else e.looking_at(new_centre) for i, e in enumerate(base)]
        renderer.set_eyes(eyes)
        second = renderer.render(seed=1)
        new = [k for k in _kernels() if k["hash"] not in seen]
        assert not new, f"{len(new)} kernels compiled anew, sizes {[k['size'] for k in new]}"

        # The same through render(eyes=...), with another move.
        objects.move("target", position=(-0.1, 0.05, 1.2), radius=0.08)
        third = renderer.render(eyes=[e.rotated(**pose()) for e in base], seed=2)
        new = [k for k in _kernels() if k["hash"] not in seen]
        assert not new, f"{len(new)} kernels compiled anew, sizes {[k['size'] for k in new]}"
    finally:
        dr.set_flag(dr.JitFlag.KernelHistory, False)

    # The data did change: the sphere is where it was moved, in the new poses.
    _lit_matches_sphere(second, new_centre, new_radius)
    _lit_matches_sphere(third, (-0.1, 0.05, 1.2), 0.08)
    np.testing.assert_allclose(second.to_world, np.stack([e.to_world() for e in eyes]))
    for v in range(0, len(base), 2):
        # The views that foveate the sphere see it on the fovea.
        fovea = np.argsort(second.retinas[v].eccentricity)[:20]
        assert np.all(second.colors(v)[fovea].max(axis=1) > 0)
    assert not np.array_equal(first.onv, second.onv)


def test_frozen_render_equals_a_traced_one_as_poses_and_objects_change(rgb):
    """RetinaRenderer.frozen replays one recording with the new data: the ONVs of a traced
    mi.render to the bit, while the eyes turn, the sphere moves (a new BVH each time) and changes
    colour."""
    import mitsuba as mi

    rng = np.random.default_rng(4)
    scene = biolab.load_scene("foveation")
    objects = biolab.SceneObjects(scene)
    assert not biolab.RetinaRenderer(scene, biolab.Binocular(), spp=2).frozen       # opt-in
    renderer = biolab.RetinaRenderer(scene, biolab.Binocular(), spp=2, frozen=True)
    colour = next(k for k in objects.params.keys() if k.startswith("target.") and k.endswith("reflectance.value"))
    for k in range(12):
        objects.move("target", position=(rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), rng.uniform(0.6, 1.4)),
                     radius=rng.uniform(0.03, 0.1))
        if k % 3 == 1:       # a BSDF value (the synthesis's set_color): traversed, followed
            objects.params[colour] = mi.Color3f(*(float(c) for c in rng.uniform(0.2, 1.0, 3)))
            objects.params.update()
        eyes = [e.rotated(theta=rng.uniform(-20, 20), phi=rng.uniform(-20, 20)) for e in biolab.Binocular()]
        renderer.frozen = True
        frozen = renderer.render(eyes, seed=k).onv
        renderer.frozen = False
        traced = renderer.render(eyes, seed=k).onv
        assert np.array_equal(frozen, traced) and frozen.max() > 0
        assert k == 0 or not np.array_equal(frozen, previous)
        previous = frozen
    assert renderer._frozen_render.n_recordings <= 3      # replayed, not recorded per call


def test_same_seed_same_onv_other_seed_other_noise(rgb):
    eye = biolab.Eye(side="right", position=(-0.0315, 0, 0)).looking_at((-0.2, -0.15, 1.0))
    a = biolab.render_onv("foveation", [eye], spp=4, seed=5).onv
    b = biolab.render_onv("foveation", [eye], spp=4, seed=5).onv  # a new renderer, same seed
    c = biolab.render_onv("foveation", [eye], spp=4, seed=6).onv
    np.testing.assert_array_equal(a, b)
    red_a, red_c = a[0, :3600], c[0, :3600]  # the scene is grey: one channel says it all
    lit = red_a > 0
    assert lit.sum() > 100
    assert np.array_equal(lit, red_c > 0)  # the same receptors see the sphere ...
    assert (red_a[lit] != red_c[lit]).mean() > 0.9  # ... with other noise ...
    # ... of the same mean: receptors are independent, so the mean difference has standard
    # error std(diff) / sqrt(n).
    diff = (red_a[lit] - red_c[lit]).astype(np.float64)
    assert abs(diff.mean()) < 4 * diff.std() / np.sqrt(lit.sum())


XML = """<scene version="3.0.0">
    <integrator type="direct"/>
    <emitter type="constant"><rgb name="radiance" value="0.05"/></emitter>
    <emitter type="point"><point name="position" x="0.5" y="1" z="-0.5"/><rgb name="intensity" value="8"/></emitter>
    <shape type="sphere">
        <point name="center" x="0.05" y="-0.03" z="0.6"/><float name="radius" value="0.1"/>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.2, 0.7, 0.4"/></bsdf>
    </shape>
    <sensor type="retina">
        <string name="layout" value="{layout}"/>
        <string name="eye" value="right"/>
        <integer name="seed" value="3"/>
        {extra}
        <transform name="to_world"><lookat origin="-0.0315, 0, 0" target="-0.0315, 0, 1" up="0, 1, 0"/></transform>
        <sampler type="independent"><integer name="sample_count" value="4"/></sampler>
    </sensor>
</scene>
"""


def test_xml_sensor_equals_python_api(rgb, tmp_path):
    import mitsuba as mi

    eye = biolab.Eye(side="right", position=(-0.0315, 0, 0), seed=3)
    path = tmp_path / "scene.xml"
    path.write_text(XML.format(layout="noisy_log_polar", extra=""))
    for scene in (mi.load_string(XML.format(layout="noisy_log_polar", extra="")), mi.load_file(str(path)),
                  biolab.load_scene(path)):
        img = np.asarray(mi.render(scene, seed=0))
        assert img.shape == (1, 3600, 3)
        expected = biolab.render_onv(scene, [eye], spp=4, seed=0)
        np.testing.assert_array_equal(img[0], expected.colors(0))
        assert img.max() > 0

    sensor = scene.sensors()[0]
    params = mi.traverse(sensor)
    assert {"poses", "retina_index"} <= set(params.keys())
    np.testing.assert_allclose(np.asarray(params["poses"]).reshape(3, 4), eye.to_world()[:3], atol=1e-7)
    np.testing.assert_array_equal(np.asarray(params["retina_index"]), [0])
    # A pose set through traverse is what the next render uses.
    turned = eye.rotated(theta=12, phi=-7)
    params["poses"] = mi.Float(turned.to_world()[:3].reshape(-1).astype(np.float32))
    params.update()
    img = np.asarray(mi.render(scene, seed=0))
    np.testing.assert_array_equal(img[0], biolab.render_onv(scene, [turned], spp=4, seed=0).colors(0))


def test_xml_layout_parameters(rgb):
    import mitsuba as mi

    extra = '<integer name="layout_rings" value="10"/><integer name="layout_angles" value="36"/>'
    scene = mi.load_string(XML.format(layout="log_polar", extra=extra))
    img = np.asarray(mi.render(scene, seed=0))
    assert img.shape == (1, 360, 3)
    eye = biolab.Eye(side="right", position=(-0.0315, 0, 0), seed=3, layout="log_polar",
                     layout_params={"rings": 10, "angles": 36})
    np.testing.assert_array_equal(img[0], biolab.render_onv(scene, [eye], spp=4, seed=0).colors(0))


def test_xml_bad_layout_gives_one_line_error(rgb, tmp_path):
    import mitsuba as mi

    path = tmp_path / "bad.xml"
    path.write_text(XML.format(layout="no_such_layout", extra=""))
    # Mitsuba's loader wraps the plugin's exception in a RuntimeError with a traceback ...
    with pytest.raises(Exception, match="no_such_layout"):
        mi.load_file(str(path))
    # ... biolab.load_scene turns it back into one clean line.
    with pytest.raises(biolab.BiolabError) as info:
        biolab.load_scene(path)
    msg = str(info.value)
    assert "\n" not in msg and "Traceback" not in msg
    assert re.search(r"unknown layout 'no_such_layout'; known layouts: .*noisy_log_polar", msg), msg
    assert not re.search(r"BiolabError: ", msg), msg
    assert "bad.xml" in msg

    path.write_text(XML.format(layout="log_polar", extra='<integer name="layout_bogus" value="3"/>'))
    with pytest.raises(biolab.BiolabError, match="has no parameter 'bogus'") as info:
        biolab.load_scene(path)
    assert "\n" not in str(info.value)


def test_scene_without_integrator_is_a_one_line_error(rgb):
    # mi.render raises a bare Exception here; the lab says what to add instead.
    with pytest.raises(biolab.BiolabError, match="no integrator") as info:
        biolab.render_onv({"type": "scene", "env": constant_env(1.0)}, [biolab.Eye()], spp=1)
    assert "\n" not in str(info.value)
