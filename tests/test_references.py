"""Image reference tests: fresh ONVs of the bundled scenes against ``tests/references/``.

Regenerate the references (after an *intended* change) with ``make references``, i.e.
``.venv/bin/python tests/make_references.py``; see that script for what the files hold.

The ONV test is Mitsuba's render-test methodology applied per photoreceptor value
------------------------------------------------------------------------------------
For every view, receptor i and channel c (one "value"), with the reference of ``K_r`` passes of
``spp_r`` samples and the fresh render of ``K_t`` passes of ``spp_t`` samples (other seeds):

* per-sample variance, pooled over both (a pass mean of ``spp`` samples has variance σ²/spp):
  ``σ² = [(K_r−1)·spp_r·s_r² + (K_t−1)·spp_t·s_t²] / (K_r + K_t − 2)``, with ``s²`` the unbiased
  per-pass variances (the reference stores ``var_mean = s_r² / K_r``);
* ``Z = (mean_t − mean_r) / sqrt(var_t + var_r)``, ``var_t = σ²/(spp_t·K_t)``,
  ``var_r = σ²/(spp_r·K_r)``; two-sided p-value ``p = erfc(|Z|/√2)``;
* the value passes when ``p > α_i``, with the Šidák-corrected ``α_i = 1 − (1 − α)^(1/M)`` for a
  family-wise ``α = ALPHA`` over the view's ``M = 3N`` values;
* values whose σ² is ~0 in both renders (background receptors: every sample is exactly 0) cannot
  be Z-tested; they pass when ``|mean_t − mean_r| <= EXACT_ATOL + EXACT_RTOL·|mean_r|``;
* a receptor passes when its three channels pass, and a view passes when at least
  ``PASS_FRACTION`` = 99.75 % of its receptors pass (Mitsuba: 99.75 % of the pixels).

Pooling the variance (rather than Mitsuba's reference-only variance) keeps a receptor that never
varied in the reference but varies now (a newly grazed silhouette) from dividing by zero.

The response-map test (choice: pure function + statistics, not a raster Z-test)
-------------------------------------------------------------------------------
``response_image`` is a pure, deterministic function of the ONV and the layout, but a nonlinear
one (Voronoi mosaic, a percentile white point, the sRGB curve), so the variance of a raster pixel
does not follow simply from the receptors'. The test therefore checks the two halves separately:
(1) ``response_image`` of the *stored* reference mean ONV reproduces the stored PNG (8-bit, exact
bar ``RASTER_MAX_PIXEL_FRACTION`` of pixels within one level, for platform rounding), so a change
of the viz code shows up; and (2) the fresh ONVs pass the Z-test above, so the fresh response map
is the raster of an ONV statistically equal to the reference's. Together they say the fresh
response map is the reference picture up to Monte Carlo noise.

Power: ``test_perturbed_scene_fails`` moves the target sphere by 1 cm and dims the point light
by 10 %, and asserts that the same comparison then fails. At the test's 8 × 256 spp against the
reference's 64 × 256 spp, a 2 mm move already fails ~2 % of the foveating views' receptors and a
10 % dimmer light ~8-18 % (limit 0.25 %); the straight-ahead views see the sphere with few
receptors, which is why the criterion is applied per view, not to all views pooled. Under the
null (fresh seeds) no receptor fails and the robust sd of Z is 1.00 ± 0.03.
"""

from __future__ import annotations

import functools
import importlib.util
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from scipy.special import erfc, erfcinv

_SPEC = importlib.util.spec_from_file_location("biolab_make_references",
                                               Path(__file__).with_name("make_references.py"))
refs = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(refs)

ALPHA = 0.01
PASS_FRACTION = 0.9975
EXACT_ATOL = 1e-6
EXACT_RTOL = 1e-5
#: σ² (per-sample variance) at or below which a value counts as noiseless.
ZERO_VARIANCE = 1e-14
RASTER_MAX_PIXEL_FRACTION = 1e-3
REGENERATE = f"if the change is intended, regenerate the references: {refs.COMMAND}"

SCENES = refs.scene_names()


# ----------------------------------------------------------------------------- the comparison
@dataclass
class Comparison:
    """The per-receptor Z-test of one scene's views (see the module docstring)."""

    views: list[str]
    z: np.ndarray              # (B, 3, N) Z statistic (0 where noiseless)
    p: np.ndarray              # (B, 3, N) two-sided p-value (1 or 0 where noiseless)
    value_ok: np.ndarray       # (B, 3, N) bool
    receptor_ok: np.ndarray    # (B, N) bool
    alpha_i: np.ndarray        # (B,) Šidák-corrected per-value level
    test_mean: np.ndarray      # (B, 3, N)
    ref_mean: np.ndarray       # (B, 3, N)
    sd: np.ndarray             # (B, 3, N) standard deviation of the difference
    noiseless: np.ndarray      # (B, 3, N) bool: compared for equality, not Z-tested

    @property
    def failing_fraction(self) -> np.ndarray:
        """(B,) fraction of each view's receptors that fail."""
        return 1.0 - self.receptor_ok.mean(axis=1)

    @property
    def passed(self) -> bool:
        return bool(np.all(self.receptor_ok.mean(axis=1) >= PASS_FRACTION))

    def worst(self, count: int = 10) -> list[str]:
        """The ``count`` most significant failing receptors (their worst channel), one line each."""
        # Severity: |Z| of a failing Z-tested value, inf for a failing noiseless one.
        severity = np.where(self.value_ok, -1.0, np.where(self.noiseless, np.inf, np.abs(self.z)))
        channel = severity.argmax(axis=1)                                    # (B, N)
        worst = np.take_along_axis(severity, channel[:, None], axis=1)[:, 0]  # (B, N)
        bad = np.argwhere(~self.receptor_ok)
        order = np.argsort(-worst[tuple(bad.T)], kind="stable")[:count] if len(bad) else []
        lines = []
        for b, i in bad[order]:
            c = channel[b, i]
            lines.append(f"  {self.views[b]:>10} receptor {i:5d} {'RGB'[c]}: ref {self.ref_mean[b, c, i]:.6g} "
                         f"test {self.test_mean[b, c, i]:.6g} sd {self.sd[b, c, i]:.3g} "
                         f"Z {self.z[b, c, i]:+.2f} p {self.p[b, c, i]:.3g}"
                         + (" (noiseless: compared for equality)" if self.noiseless[b, c, i] else ""))
        return lines

    def summary(self) -> str:
        return "; ".join(f"{v}: {100 * f:.3f}% receptors fail (limit {100 * (1 - PASS_FRACTION):.2f}%)"
                         for v, f in zip(self.views, self.failing_fraction))


def z_test(test_mean, test_var_mean, test_passes: int, test_spp: int,
           ref_mean, ref_var_mean, ref_passes: int, ref_spp: int, views) -> Comparison:
    """Compare a fresh render against a reference, per receptor value (module docstring).

    Means and ``var_mean`` (variance of the mean over passes) are (B, 3N) arrays.
    """
    b = len(test_mean)
    shape = (b, 3, -1)
    tm, rm = (np.asarray(a, np.float64).reshape(shape) for a in (test_mean, ref_mean))
    tv, rv = (np.asarray(a, np.float64).reshape(shape) for a in (test_var_mean, ref_var_mean))
    dof_t, dof_r = test_passes - 1, ref_passes - 1
    # var_mean · K = per-pass variance s²; s² · spp = per-sample variance.
    sigma2 = (dof_t * test_spp * test_passes * tv + dof_r * ref_spp * ref_passes * rv) / (dof_t + dof_r)
    var = sigma2 * (1.0 / (test_spp * test_passes) + 1.0 / (ref_spp * ref_passes))
    diff = tm - rm
    noiseless = sigma2 <= ZERO_VARIANCE
    sd = np.sqrt(var)
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(noiseless, 0.0, diff / np.where(noiseless, 1.0, sd))
    p = erfc(np.abs(z) / np.sqrt(2.0))
    exact = np.abs(diff) <= EXACT_ATOL + EXACT_RTOL * np.abs(rm)
    p = np.where(noiseless, exact.astype(float), p)
    m = tm.shape[1] * tm.shape[2]
    alpha_i = np.full(b, -np.expm1(np.log1p(-ALPHA) / m))
    value_ok = np.where(noiseless, exact, p > alpha_i[:, None, None])
    return Comparison(list(views), z, p, value_ok, value_ok.all(axis=1), alpha_i, tm, rm, sd, noiseless)


# ----------------------------------------------------------------------------- references, renders
@functools.lru_cache(maxsize=None)
def reference(name: str) -> dict:
    path = refs.REFERENCES_DIR / f"{name}.npz"
    if not path.is_file():
        pytest.fail(f"no reference {path} for the bundled scene {name!r}: {REGENERATE}")
    with np.load(path) as z:
        data = {k: z[k] for k in z.files}
    data["meta"] = json.loads(str(data["meta"]))
    return data


def views_of(scene, ref: dict):
    """The reference's views for a loaded scene, checked against the stored poses and retinas."""
    names, eyes = refs.views(scene)
    meta = ref["meta"]
    assert names == [v["name"] for v in meta["views"]], f"the views changed: {REGENERATE}"
    poses = np.stack([e.to_world() for e in eyes])
    assert np.allclose(poses, ref["to_world"], atol=1e-9), f"the eyes' poses changed: {REGENERATE}"
    xy = np.stack([e.retina.xy for e in eyes])
    assert xy.shape == ref["retina_xy"].shape and np.allclose(xy, ref["retina_xy"], atol=1e-5), \
        f"the photoreceptor layouts changed: {REGENERATE}"
    return names, eyes


def fresh(scene, eyes, seed_offset: int = 0):
    """Mean and variance of the mean of the test's passes (seeds disjoint from the reference's)."""
    seeds = [refs.TEST_SEED + seed_offset + k for k in range(refs.TEST_PASSES)]
    return refs.pass_statistics(refs.render_passes(scene, eyes, refs.TEST_SPP, seeds))


@functools.lru_cache(maxsize=None)
def fresh_comparison(name: str) -> Comparison:
    """The Z-test of a fresh render of bundled scene ``name`` (rendered once per session)."""
    import biolab
    from biolab.render import load_scene

    ref = reference(name)
    biolab.use_variant(refs.VARIANT)
    scene = load_scene(name)
    names, eyes = views_of(scene, ref)
    mean, var_mean = fresh(scene, eyes)
    return compare(mean, var_mean, ref, names)


def compare(mean, var_mean, ref: dict, names) -> Comparison:
    meta = ref["meta"]
    return z_test(mean, var_mean, refs.TEST_PASSES, refs.TEST_SPP,
                  ref["mean"], ref["var_mean"], meta["passes"], meta["spp"], names)


def save_diff_picture(cmp: Comparison, layouts, path: Path) -> Path:
    """Response maps of a comparison: one row per view; columns reference, fresh and Z-map, for
    the whole retina and then the central 2 mm (``refs.RASTER_EXTENTS_MM``).

    Z-map: red = |Z| / Z_crit of the receptor's worst channel (clipped), white = failing receptor.
    """
    from biolab.viz import response_image

    rows = []
    for b, lay in enumerate(layouts):
        z_crit = np.sqrt(2.0) * erfcinv(cmp.alpha_i[b])
        level = np.clip(np.abs(cmp.z[b]).max(axis=0) / z_crit, 0, 1)
        fail = (~cmp.receptor_ok[b]).astype(float)
        zmap = np.concatenate([np.maximum(level, fail), fail, fail])
        row = []
        for extent in refs.RASTER_EXTENTS_MM:
            for onv, white in ((cmp.ref_mean[b].ravel(), None), (cmp.test_mean[b].ravel(), None), (zmap, 1.0)):
                row.append(refs.to_uint8(response_image(onv, lay, refs.RASTER_SIZE, extent_mm=extent, white=white)))
        rows.append(row)
    refs.write_png(path, refs.tile(np.asarray(rows)),
                   {"Description": "rows: " + ", ".join(cmp.views) + "; columns: reference, fresh, "
                    "Z-map (whole retina), then the same for the central 2 mm"})
    return path


def _fail_message(cmp: Comparison, name: str, picture: Path) -> str:
    return "\n".join([f"{name}: fresh ONVs differ from the reference: {cmp.summary()}",
                      "most significant failing values:", *cmp.worst(), f"diff picture: {picture}",
                      REGENERATE])


# ----------------------------------------------------------------------------- tests
def test_every_bundled_scene_has_a_reference():
    missing = [s for s in SCENES if not (refs.REFERENCES_DIR / f"{s}.npz").is_file()
               or not (refs.REFERENCES_DIR / f"{s}.png").is_file()]
    assert SCENES and not missing, f"no reference for {missing}: {REGENERATE}"


@pytest.mark.parametrize("name", SCENES)
def test_reference_metadata(name):
    import biolab

    ref = reference(name)
    meta = ref["meta"]
    b, n = len(meta["views"]), meta["n"]
    assert meta["variant"] == refs.VARIANT and meta["scene"] == name
    assert ref["mean"].shape == ref["var_mean"].shape == (b, 3 * n)
    assert ref["mean"].dtype == ref["var_mean"].dtype == np.float32
    assert np.all(np.isfinite(ref["mean"])) and np.all(ref["var_mean"] >= 0)
    test_seeds = set(range(refs.TEST_SEED, refs.TEST_SEED + refs.TEST_PASSES))
    assert not test_seeds & set(meta["seeds"]), "test and reference passes must use different seeds"
    assert len(meta["seeds"]) == meta["passes"] >= 2
    assert meta["biolab_version"] == biolab.__version__, (
        f"reference made by biolab {meta['biolab_version']}, this is {biolab.__version__}: "
        f"check the change and regenerate with `make references`")


@pytest.mark.parametrize("name", SCENES)
def test_onv_matches_reference(name, tmp_path):
    cmp = fresh_comparison(name)
    if not cmp.passed:
        picture = save_diff_picture(cmp, _layouts(name), tmp_path / f"{name}_diff.png")
        pytest.fail(_fail_message(cmp, name, picture))


@pytest.mark.parametrize("name", SCENES)
def test_z_statistic_is_calibrated(name):
    """Under the null the noisy values' Z are ~N(0, 1): the test is neither blind nor paranoid.

    A variance overestimated 2× would make the Z-test pass nearly anything; this catches it.
    """
    cmp = fresh_comparison(name)
    z = cmp.z[~cmp.noiseless]
    assert z.size > 300, f"{name}: only {z.size} noisy values to test"
    robust_sd = np.median(np.abs(z)) / 0.6745
    assert 0.8 < robust_sd < 1.25, f"{name}: robust sd of Z is {robust_sd:.3f}, expected ~1"
    assert abs(np.median(z)) < 0.1, f"{name}: median Z is {np.median(z):+.3f}, expected ~0"


def _layouts(name):
    import biolab
    from biolab.render import load_scene

    biolab.use_variant(refs.VARIANT)
    return [e.retina for e in refs.views(load_scene(name))[1]]


@pytest.mark.parametrize("name", SCENES)
def test_response_map_matches_reference(name, tmp_path):
    """The stored PNG is the response map of the stored mean ONV (pure function), and the fresh
    ONVs pass the Z-test (so the fresh response map is the reference's up to noise)."""
    ref = reference(name)
    meta = ref["meta"]
    png = refs.REFERENCES_DIR / f"{name}.png"
    layouts = _layouts(name)
    extents = meta["raster_extents_mm"]
    stored = refs.untile(refs.read_png(png), len(extents), len(layouts), meta["raster_size"], meta["raster_gap"])
    again = refs.rasters(ref["mean"], layouts, meta["raster_size"], extents)
    assert stored.shape == again.shape
    delta = np.abs(stored.astype(int) - again.astype(int))
    off = np.mean(delta.max(axis=-1) > 0)
    if delta.max() > 1 or off > RASTER_MAX_PIXEL_FRACTION:
        picture = tmp_path / f"{name}_raster_diff.png"
        refs.write_png(picture, refs.tile(np.concatenate([stored, again, np.minimum(255, 32 * delta).astype(np.uint8)])),
                       {"Description": "row groups: stored, recomputed, 32x |difference|"})
        pytest.fail(f"{name}: response_image of the reference ONV no longer reproduces {png}: "
                    f"{100 * off:.3f}% pixels differ, by up to {delta.max()} levels; picture: {picture}; "
                    f"{REGENERATE}")
    cmp = fresh_comparison(name)
    assert cmp.passed, _fail_message(cmp, name, save_diff_picture(cmp, layouts, tmp_path / f"{name}_diff.png"))
    # The lit (non-black) part of the fresh picture is the reference's, bar Monte Carlo noise in
    # receptors whose mean is nearly black.
    fresh_maps = refs.rasters(cmp.test_mean.reshape(len(layouts), -1).astype(np.float32), layouts,
                              meta["raster_size"], extents)
    lit_ref, lit_fresh = again.max(axis=-1) > 0, fresh_maps.max(axis=-1) > 0
    assert np.mean(lit_ref != lit_fresh) < 0.01, f"{name}: the fresh response map's lit region moved"


def _default(name: str, parameter: str) -> float | None:
    """The XML default of a ``$parameter`` of a bundled scene, if it has one."""
    import xml.etree.ElementTree as ET

    from biolab.resources import scene_path

    for node in ET.parse(scene_path(name)).getroot().iter("default"):
        if node.get("name") == parameter:
            return float(node.get("value"))
    return None


@pytest.mark.parametrize("perturbation", ["move_target_1cm", "light_minus_10pct"])
@pytest.mark.parametrize("name", SCENES)
def test_perturbed_scene_fails(name, perturbation):
    """The comparison has power: a slightly changed scene must fail it."""
    import biolab
    from biolab.render import SceneObjects, load_scene

    ref = reference(name)
    biolab.use_variant(refs.VARIANT)
    names, eyes = views_of(load_scene(name), ref)   # the reference's eyes, aimed at the unmoved target
    if perturbation == "move_target_1cm":
        scene = load_scene(name)
        objects = SceneObjects(scene)
        assert "target" in objects.ids(), f"bundled scene {name} needs a sphere with id 'target'"
        objects.move("target", position=objects.position("target") + np.array([0.01, 0.0, 0.0]))
    else:
        light = _default(name, "light")
        assert light is not None, f"bundled scene {name} needs a $light parameter"
        scene = load_scene(name, light=str(0.9 * light))
    mean, var_mean = fresh(scene, eyes, seed_offset=10_000)
    cmp = compare(mean, var_mean, ref, names)
    assert not cmp.passed, f"{perturbation} went unnoticed: {cmp.summary()}"
    assert cmp.failing_fraction.max() > 1 - PASS_FRACTION
