"""Spectral ONVs (``llvm_ad_spectral``): each photoreceptor reports its own class's excitation.

Oracle: in an equal-energy constant environment of radiance 1 per nm (``{'type': 'uniform'}``;
a plain float would become D65), photoreceptor i must read ``∫ s_c(λ) dλ`` for its class c,
i.e. :func:`biolab.retina.photoreceptors.sensitivity_integral` (trapezoid rule on the
colour-science curves), within the Monte Carlo noise of Mitsuba's stochastic wavelength
sampling. Every receptor of a class sees the same radiance, so the spread within a class is an
independent estimate of that noise. The four film channels are told apart by their integrals,
which differ (L ≈ 116 nm, M ≈ 95 nm, S ≈ 58 nm, rod ≈ 97 nm).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import norm

import biolab
from biolab.retina import CLASSES, assign_classes
from biolab.retina.photoreceptors import sensitivity_integral
from conftest import constant_env

SPP = 256


@pytest.fixture(scope="module")
def flat(spectral_module, tmp_path_factory):
    """A 900-photoreceptor retina with all four classes (30% rods outside the rod-free zone)."""
    layout = assign_classes(biolab.make_layout("log_polar", rings=10, angles=90, seed=1),
                            rod_fraction=0.3, seed=1)
    path = tmp_path_factory.mktemp("spectral") / "retina.csv"
    layout.save(path)  # classes travel with the positions (the 'file' layout)
    eye = biolab.Eye(layout="file", layout_params={"path": str(path)}, theta=10, phi=-5)
    scene = {"type": "scene", "integrator": {"type": "direct"}, "env": constant_env(1.0, spectral=True)}
    renderer = biolab.RetinaRenderer(scene, [eye], spp=SPP)
    return layout, renderer, renderer.render(seed=2)


def test_spectral_onv_shape(flat):
    layout, _, onv = flat
    assert onv.mode == "spectral"
    assert onv.onv.shape == (1, layout.n)
    assert onv.colors(0).shape == (layout.n,)
    np.testing.assert_array_equal(onv.classes(0), layout.classes)
    assert np.isfinite(onv.onv).all()


def test_each_class_present(flat):
    _, _, onv = flat
    counts = np.bincount(onv.classes(0), minlength=len(CLASSES))
    assert np.all(counts >= 30), dict(zip(CLASSES, counts))


def test_flat_spectrum_reads_sensitivity_integral(flat):
    _, _, onv = flat
    values, classes = onv.onv[0].astype(np.float64), onv.classes(0)
    z_crit = norm.isf((1 - (1 - 0.01) ** (1 / len(values))) / 2)  # Šidák, 1% for the whole retina
    for code, name in enumerate(CLASSES):
        v = values[classes == code]
        expected = sensitivity_integral(name)
        sd = v.std(ddof=1)
        # The noise is "a few %" at this spp, not more ...
        assert sd / expected < 0.04, (name, sd / expected)
        # ... every photoreceptor is within it ...
        assert np.all(np.abs(v - expected) < z_crit * sd), (name, v.min(), v.max(), expected)
        # ... and the class mean is unbiased, to 4 standard errors plus 0.5% for the two
        # discretisations of the curves (Mitsuba's interpolated spectrum, the trapezoid rule).
        assert abs(v.mean() - expected) < 4 * sd / np.sqrt(len(v)) + 0.005 * expected, (name, v.mean(), expected)


def test_film_channels_are_l_m_s_rod(flat):
    import mitsuba as mi

    layout, renderer, onv = flat
    img = np.asarray(mi.render(renderer.scene, sensor=renderer.sensor, spp=SPP, seed=2))
    assert img.shape == (1, layout.n, len(CLASSES))
    # Each photoreceptor's ONV value is its own class's channel of the film.
    np.testing.assert_array_equal(onv.onv[0], img[0, np.arange(layout.n), layout.classes])
    # Channel k, averaged over all photoreceptors, is CLASSES[k]'s integral; the integrals
    # differ by far more than the noise, so a swapped order cannot pass.
    means = img[0].mean(axis=0)
    integrals = np.array([sensitivity_integral(c) for c in CLASSES])
    # M and rod are closest (2.4% apart); the mean over 900 x 256 samples is good to ~0.1%.
    assert np.min(np.abs(np.subtract.outer(integrals, integrals))[~np.eye(4, dtype=bool)]) > 0.02 * integrals.min()
    np.testing.assert_allclose(means, integrals, rtol=0.005)


def test_s_cone_free_foveola(spectral):
    # The renderer classifies a class-less layout itself; the paper's retina has photoreceptors
    # inside the 0.15° foveola, and none of them may be an S cone.
    eye = biolab.Eye(side="left")
    scene = {"type": "scene", "integrator": {"type": "direct"}, "env": constant_env(1.0, spectral=True)}
    onv = biolab.render_onv(scene, [eye], spp=1)
    classes = onv.classes(0)
    ecc = onv.retinas[0].eccentricity_deg
    foveola = ecc < 0.15
    assert foveola.sum() >= 2
    assert not np.any(classes[foveola] == CLASSES.index("S"))
    # Outside, S cones are about 10% (ISETBio's 0.6:0.3:0.1), and rods are off by default.
    share = np.mean(classes[~foveola] == CLASSES.index("S"))
    assert 0.08 < share < 0.12
    assert not np.any(classes == CLASSES.index("rod"))
    assert onv.onv.shape == (1, eye.retina.n)
