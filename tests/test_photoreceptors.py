"""Photoreceptor classes (L:M:S mosaic, foveola, rods) and their spectral sensitivities."""

from __future__ import annotations

import numpy as np
import pytest

from biolab import CLASSES, BiolabError, assign_classes, make_layout
from biolab.retina import spectral_sensitivities
from biolab.retina.photoreceptors import ROD_FREE_DEG, sensitivity_integral

L, M, S, ROD = range(4)


def one_line_error(excinfo) -> str:
    message = str(excinfo.value)
    assert "\n" not in message
    return message


@pytest.fixture(scope="module")
def dense():
    """A retina with ~100 photoreceptors inside the 0.15 deg foveola."""
    return make_layout("cone_density", n=500_000)


def within_binomial(count, total, p, sigmas=4.0):
    return abs(count - total * p) <= sigmas * np.sqrt(total * p * (1 - p))


def test_classes_follow_the_lms_ratio(dense):
    codes = assign_classes(dense).classes
    outside = codes[dense.eccentricity_deg >= 0.15]
    assert set(np.unique(codes)) == {L, M, S}
    for code, p in ((L, 0.6), (M, 0.3), (S, 0.1)):
        assert within_binomial(np.sum(outside == code), len(outside), p)


def test_custom_ratio_is_normalised():
    layout = make_layout("uniform", n=20_000)
    codes = assign_classes(layout, (2, 1, 1), foveola_deg=0).classes
    for code, p in ((L, 0.5), (M, 0.25), (S, 0.25)):
        assert within_binomial(np.sum(codes == code), len(codes), p)
    only_l = assign_classes(layout, (1, 0, 0)).classes
    assert (only_l == L).all()


def test_no_s_cones_in_the_foveola(dense):
    ecc = dense.eccentricity_deg
    inside = ecc < 0.15
    assert inside.sum() > 50
    codes = assign_classes(dense, seed=5).classes
    assert not (codes[inside] == S).any()
    # The foveola's photoreceptors are L or M in the 2:1 ratio of 0.6:0.3.
    assert within_binomial(np.sum(codes[inside] == L), inside.sum(), 2 / 3)
    wide = assign_classes(dense, foveola_deg=2.0, seed=5).classes
    assert not (wide[ecc < 2.0] == S).any()
    assert (wide[ecc >= 2.0] == S).any()
    none_free = assign_classes(dense, foveola_deg=0.0, seed=5).classes
    assert (none_free[inside] == S).any()
    # Widening the foveola turns only the S cones it covers into L or M.
    changed = none_free != wide
    assert (none_free[changed] == S).all() and (ecc[changed] < 2.0).all()
    assert np.array_equal(none_free[ecc >= 2.0], wide[ecc >= 2.0])


def test_assignment_is_deterministic():
    layout = make_layout("noisy_log_polar", seed=0, eye="left")
    a = assign_classes(layout, seed=3).classes
    assert np.array_equal(a, assign_classes(layout, seed=3).classes)
    assert not np.array_equal(a, assign_classes(layout, seed=4).classes)
    from_generator = assign_classes(layout, seed=np.random.default_rng(3)).classes
    assert np.array_equal(a, from_generator)


def test_existing_classes_are_kept():
    layout = make_layout("uniform", n=100)
    given = layout.with_classes(np.full(100, M))
    assert assign_classes(given) is given
    classified = assign_classes(layout)
    assert classified.classes is not None and layout.classes is None
    assert np.array_equal(classified.xy, layout.xy)
    assert classified.class_names()[0] in CLASSES


def test_rods_only_outside_the_rod_free_zone(dense):
    ecc = dense.eccentricity_deg
    assert not (assign_classes(dense).classes == ROD).any()  # no rods by default
    codes = assign_classes(dense, rod_fraction=0.5, seed=1).classes
    free = ecc < ROD_FREE_DEG
    assert free.sum() > 100
    assert not (codes[free] == ROD).any()
    assert within_binomial(np.sum(codes[~free] == ROD), (~free).sum(), 0.5)
    cones = codes[~free & (codes != ROD)]
    assert within_binomial(np.sum(cones == S), len(cones), 0.1)
    all_rods = assign_classes(dense, rod_fraction=1.0, rod_free_deg=10.0).classes
    assert (all_rods[ecc >= 10.0] == ROD).all() and not (all_rods[ecc < 10.0] == ROD).any()
    assert ROD_FREE_DEG == pytest.approx(1.25 / 2)


@pytest.mark.parametrize("kwargs, named", [
    ({"lms_ratio": (0.6, -0.3, 0.1)}, "lms_ratio"),
    ({"lms_ratio": (0, 0, 0)}, "positive sum"),
    ({"lms_ratio": (0.6, 0.4)}, "three numbers"),
    ({"lms_ratio": "LMS"}, "three numbers"),
    ({"lms_ratio": (0, 0, 1)}, "foveola"),
    ({"foveola_deg": -1}, "[0.0, 90.0]"),
    ({"foveola_deg": 91}, "foveola_deg=91"),
    ({"rod_fraction": 1.5}, "rod_fraction=1.5"),
    ({"rod_free_deg": -0.1}, "rod_free_deg=-0.1"),
    ({"seed": -1}, "seed=-1"),
])
def test_bad_arguments_give_one_line_errors(kwargs, named):
    layout = make_layout("cone_density", n=2000)
    with pytest.raises(BiolabError) as exc:
        assign_classes(layout, **kwargs)
    assert named in one_line_error(exc)


def test_assign_classes_needs_a_layout():
    with pytest.raises(BiolabError) as exc:
        assign_classes(np.zeros((3, 2)))
    assert "RetinaLayout" in one_line_error(exc)


# --- spectral sensitivities ------------------------------------------------------------------

def test_sensitivities_are_peak_normalised_at_known_wavelengths():
    curves = spectral_sensitivities()
    assert set(curves) == {"L", "M", "S", "rod"}
    # Energy-based peaks; dividing by wavelength gives the quantal peaks usually quoted.
    energy = {"L": 570, "M": 543, "S": 442, "rod": 507}
    quanta = {"L": 566, "M": 541, "S": 441}
    for cls, (wl, values) in curves.items():
        assert wl.shape == values.shape and np.all(np.diff(wl) == 1.0)
        assert values.max() == 1.0 and values.min() >= 0.0
        assert abs(wl[np.argmax(values)] - energy[cls]) <= 1.5
        if cls in quanta:
            assert abs(wl[np.argmax(values / wl)] - quanta[cls]) <= 1
    assert curves["L"][0][[0, -1]].tolist() == [390.0, 830.0]
    assert curves["rod"][0][[0, -1]].tolist() == [380.0, 780.0]


def test_sensitivities_are_cached_and_read_only():
    a, b = spectral_sensitivities(), spectral_sensitivities()
    assert a["L"][1] is b["L"][1]
    with pytest.raises(ValueError):
        a["L"][1][0] = 5.0
    a.pop("L")  # the returned dict is the caller's own
    assert "L" in spectral_sensitivities()


def test_sensitivities_resample():
    wl = np.arange(350.0, 851.0, 10.0)
    curves = spectral_sensitivities(wl)
    native = spectral_sensitivities()
    for cls, (w, v) in curves.items():
        assert np.array_equal(w, wl)
        nw, nv = native[cls]
        on_grid = (wl >= nw[0]) & (wl <= nw[-1])
        assert np.allclose(v[on_grid], nv[np.searchsorted(nw, wl[on_grid])])
        assert (v[~on_grid] == 0).all()
    with pytest.raises(BiolabError) as exc:
        spectral_sensitivities([-5.0, 500.0])
    assert "wavelengths" in one_line_error(exc)


def test_sensitivity_integral():
    native = spectral_sensitivities()
    for cls in ("L", "M", "S", "rod"):
        wl, values = native[cls]
        integral = sensitivity_integral(cls)
        assert integral == pytest.approx(np.sum(0.5 * (values[1:] + values[:-1]) * np.diff(wl)))
        assert 40.0 < integral < 150.0  # peak 1 and widths of tens of nm
    # S cones are the narrowest of the cones, L the broadest.
    assert sensitivity_integral("S") < sensitivity_integral("M") < sensitivity_integral("L")
    with pytest.raises(BiolabError) as exc:
        sensitivity_integral("X")
    assert "L, M, S, rod" in one_line_error(exc)
