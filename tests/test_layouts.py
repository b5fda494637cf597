"""Retina layouts: the built-in ones, the file format, parameter checks and third-party plugins."""

from __future__ import annotations

import sys
from importlib.metadata import EntryPoint

import numpy as np
import pytest

import biolab
import biolab.registry
from biolab import BiolabError, available_layouts, make_layout, register_layout
from biolab.retina import layouts
from biolab.retina.builtin.cone_density import (cone_density_per_deg2, cone_density_per_mm2,
                                                human_eccentricity_deg, human_retinal_mm)

SIGMA_MM = 0.05  # sqrt of the paper's noise variance 0.0025 mm²


def one_line_error(excinfo) -> str:
    message = str(excinfo.value)
    assert "\n" not in message and message.strip() == message
    return message


@pytest.fixture
def fresh_registry(monkeypatch):
    """Let a test register layouts and rediscover plugins without leaking them into others."""
    monkeypatch.setattr(layouts, "_factories", dict(layouts._factories))
    monkeypatch.setattr(layouts, "_discovered", False)


# --- log-polar -------------------------------------------------------------------------------

def test_noisy_log_polar_has_40_rings_of_90():
    layout = make_layout("noisy_log_polar", seed=0, eye="left")
    assert layout.n == 3600
    rings, counts = np.unique(layout.rings, return_counts=True)
    assert rings.tolist() == list(range(1, 41))
    assert (counts == 90).all()


def test_log_polar_ring_radii_are_geometric():
    layout = make_layout("log_polar")
    r = np.hypot(*layout.xy.T).reshape(40, 90)
    assert np.allclose(r, r[:, :1], rtol=1e-12)  # one radius per ring
    ratios = r[1:, 0] / r[:-1, 0]
    assert np.allclose(ratios, ratios[0], rtol=1e-9)
    assert ratios[0] == pytest.approx((83.75 / 0.5) ** (1 / 39))
    angles = np.degrees(layout.polar_angle.reshape(40, 90)[0]) % 360
    assert np.allclose(angles, np.arange(0, 360, 4))


def test_log_polar_spans_fovea_to_half_the_field_of_view():
    ecc = make_layout("log_polar").eccentricity_deg
    assert ecc.min() == pytest.approx(0.5)
    assert ecc.min() < 2.5  # the innermost ring lies within the fovea
    assert ecc.max() == pytest.approx(83.75)


@pytest.mark.parametrize("eye", ["left", "right"])
def test_noisy_rings_keep_their_nominal_radii(eye):
    nominal = make_layout("log_polar")
    noisy = make_layout("noisy_log_polar", seed=3, eye=eye)
    # The radial component of the noise is unbiased, unlike |xy| near the centre.
    unit = nominal.xy / np.hypot(*nominal.xy.T)[:, None]
    radial = np.sum(noisy.xy * unit, axis=1).reshape(40, 90)
    r_nominal = np.hypot(*nominal.xy.T).reshape(40, 90)[:, 0]
    assert np.abs(radial.mean(axis=1) - r_nominal).max() < 4 * SIGMA_MM / np.sqrt(90)
    ecc = noisy.eccentricity_deg
    assert ecc.min() < 2.5
    tolerance = np.degrees(5 * SIGMA_MM / noisy.radius_mm)  # 1.2 deg
    assert abs(ecc.max() - 83.75) < tolerance
    assert noisy.field_of_view_deg == pytest.approx(167.5, abs=2 * tolerance)


def test_noise_scrambles_the_fovea_but_not_the_periphery():
    nominal = np.hypot(*make_layout("log_polar").xy.T).reshape(40, 90)[:, 0]
    gaps = np.diff(nominal)
    # From the first ring whose gap to the next is 8 sigma, rings cannot swap (in practice).
    first = int(np.argmax(gaps > 8 * SIGMA_MM))
    assert 20 <= first <= 27
    assert gaps[0] < SIGMA_MM  # the innermost rings are far closer than the noise
    for seed in range(3):
        for eye in ("left", "right"):
            r = np.hypot(*make_layout("noisy_log_polar", seed=seed, eye=eye).xy.T).reshape(40, 90)
            assert (r[first:-1].max(axis=1) < r[first + 1:].min(axis=1)).all()


def test_noisy_log_polar_is_deterministic_and_differs_between_eyes():
    left = make_layout("noisy_log_polar", seed=7, eye="left")
    again = make_layout("noisy_log_polar", seed=7, eye="left")
    right = make_layout("noisy_log_polar", seed=7, eye="right")
    other = make_layout("noisy_log_polar", seed=8, eye="left")
    assert np.array_equal(left.xy, again.xy)
    assert not np.allclose(left.xy, right.xy)
    assert not np.allclose(left.xy, other.xy)


def test_noise_has_the_papers_variance():
    nominal = make_layout("log_polar").xy
    noise = np.concatenate([make_layout("noisy_log_polar", seed=0, eye=e).xy - nominal
                            for e in ("left", "right")])
    assert noise.std(axis=0) == pytest.approx([SIGMA_MM, SIGMA_MM], rel=0.05)
    assert np.abs(noise.mean(axis=0)).max() < 4 * SIGMA_MM / np.sqrt(len(noise))
    quiet = make_layout("noisy_log_polar", noise_var=0.0)
    assert np.array_equal(quiet.xy, nominal)


# --- uniform ---------------------------------------------------------------------------------

@pytest.mark.parametrize("n", [1, 100, 3600, 5000])
def test_uniform_has_exactly_n(n):
    assert make_layout("uniform", n=n).n == n


def test_uniform_is_an_even_grid_reaching_half_the_field_of_view():
    layout = make_layout("uniform", n=3600)
    spacing = 12.0 * np.radians(83.75) * np.sqrt(np.pi / 3600)
    for column in layout.xy.T:
        steps = np.diff(np.unique(np.round(column, 9)))
        assert np.allclose(steps, spacing, rtol=1e-6)
    assert abs(layout.eccentricity_deg.max() - 83.75) < np.degrees(spacing / 12.0)
    assert np.hypot(*layout.xy.T).min() == pytest.approx(spacing / np.sqrt(2))


# --- cone density ----------------------------------------------------------------------------

def test_cone_density_model_follows_curcio():
    assert cone_density_per_mm2(0.0) == pytest.approx(199_000)
    assert 9.0 < cone_density_per_mm2(0.0) / cone_density_per_mm2(1.0) < 12.0
    far = cone_density_per_mm2(np.array([10.0, 15.0, 20.0]))
    assert ((far > 3_000) & (far < 6_000)).all()
    r = np.linspace(0, 21, 1000)
    assert (np.diff(cone_density_per_mm2(r)) < 0).all()
    d = np.linspace(0, 100, 1001)
    assert (np.diff(cone_density_per_deg2(d)) < 0).all()
    assert cone_density_per_deg2(0.0) == pytest.approx(199_000 * 0.268**2)


def test_watson_degrees_and_millimetres_invert():
    d = np.linspace(0, 100, 201)
    assert np.allclose(human_eccentricity_deg(human_retinal_mm(d)), d, atol=1e-9)
    assert human_retinal_mm(10.0) == pytest.approx(2.68 + 0.03427 - 0.0083309)
    assert human_eccentricity_deg(1.0) == pytest.approx(3.715, abs=0.01)
    with pytest.raises(BiolabError) as exc:
        human_eccentricity_deg(30.0)
    assert "r_mm" in one_line_error(exc)


@pytest.mark.parametrize("n", [1, 3600, 12_345])
def test_cone_density_has_exactly_n_out_to_half_the_field_of_view(n):
    layout = make_layout("cone_density", n=n)
    assert layout.n == n
    if n > 1:
        assert layout.eccentricity_deg.max() == pytest.approx(83.75, abs=0.1)
        assert layout.eccentricity_deg.min() < 0.5


def _count_between(ecc_deg, lo, hi):
    return int(np.sum((ecc_deg >= lo) & (ecc_deg < hi)))


def _model_count(lo, hi, n, fov_half=83.75):
    """Expected photoreceptors between two eccentricities (deg) under the density model."""
    psi = np.radians(np.linspace(0, fov_half, 400_001))
    f = cone_density_per_deg2(np.degrees(psi)) * np.sin(psi)
    cdf = np.concatenate([[0], np.cumsum(0.5 * (f[1:] + f[:-1]) * np.diff(psi))])
    c = np.interp(np.radians([lo, hi]), psi, cdf)
    return n * (c[1] - c[0]) / cdf[-1]


def _cap_area(lo, hi):
    return np.cos(np.radians(lo)) - np.cos(np.radians(hi))


def test_cone_density_reproduces_the_fall_from_the_centre_to_1_mm():
    n, w = 500_000, 0.1
    ecc = make_layout("cone_density", n=n).eccentricity_deg
    d1 = human_eccentricity_deg(1.0)  # 1 mm from the human foveal centre, 3.7 deg
    centre = _count_between(ecc, 0.0, w) / _cap_area(0.0, w)
    ring = _count_between(ecc, d1 - w, d1 + w) / _cap_area(d1 - w, d1 + w)
    expected = (_model_count(0.0, w, n) / _cap_area(0.0, w)) / (
        _model_count(d1 - w, d1 + w, n) / _cap_area(d1 - w, d1 + w))
    assert centre / ring == pytest.approx(expected, rel=0.05)
    # Averaging over the 0.1 deg centre flattens the peak a little; the point ratio is ~10.5.
    point = cone_density_per_deg2(0.0) / cone_density_per_deg2(d1)
    assert 9.5 < point < 11.5
    assert centre / ring == pytest.approx(point, rel=0.15)


def test_cone_density_decreases_with_eccentricity():
    n = 3600
    ecc = make_layout("cone_density", n=n).eccentricity_deg
    edges = [0, 1, 2, 4, 8, 16, 32, 64, 83.75]
    density = [_count_between(ecc, lo, hi) / _cap_area(lo, hi) for lo, hi in zip(edges[:-1], edges[1:])]
    assert (np.diff(density) < 0).all()
    for lo, hi in zip(edges[:-1], edges[1:]):
        assert abs(_count_between(ecc, lo, hi) - _model_count(lo, hi, n)) <= 2


def test_cone_density_jitter_comes_from_the_seed_and_eye():
    plain = [make_layout("cone_density", seed=s, eye=e).xy for s in (0, 1) for e in ("left", "right")]
    assert all(np.array_equal(plain[0], xy) for xy in plain)
    left = make_layout("cone_density", jitter=0.2, seed=1, eye="left")
    assert np.array_equal(left.xy, make_layout("cone_density", jitter=0.2, seed=1, eye="left").xy)
    right = make_layout("cone_density", jitter=0.2, seed=1, eye="right")
    assert not np.allclose(left.xy, right.xy)
    assert left.n == 3600
    shift = np.hypot(*(left.xy - plain[0]).T)
    assert 0 < np.median(shift) < 0.2 * 12.0 * np.radians(5)


# --- file layout -----------------------------------------------------------------------------

@pytest.mark.parametrize("suffix", [".csv", ".npy"])
def test_file_layout_round_trips(tmp_path, suffix):
    layout = biolab.assign_classes(make_layout("noisy_log_polar", seed=2, eye="right"))
    path = tmp_path / f"retina{suffix}"
    layout.save(path)
    back = make_layout("file", path=str(path))
    assert np.array_equal(back.xy, layout.xy)
    assert np.array_equal(back.classes, layout.classes)
    plain = make_layout("uniform", n=50)
    plain.save(tmp_path / f"plain{suffix}")
    back = make_layout("file", path=str(tmp_path / f"plain{suffix}"))
    assert np.array_equal(back.xy, plain.xy) and back.classes is None


def _file_error(path) -> str:
    with pytest.raises(BiolabError) as exc:
        make_layout("file", path=str(path))
    return one_line_error(exc)


def test_bad_layout_files_give_one_line_errors(tmp_path):
    assert "no such file" in _file_error(tmp_path / "missing.csv")
    (tmp_path / "retina.txt").write_text("x_mm,y_mm\n0,0\n")
    assert "'.txt'" in _file_error(tmp_path / "retina.txt")
    np.save(tmp_path / "wide.npy", np.zeros((5, 4)))
    assert "(5, 4)" in _file_error(tmp_path / "wide.npy")
    np.save(tmp_path / "flat.npy", np.zeros(5))
    assert "(5,)" in _file_error(tmp_path / "flat.npy")
    np.save(tmp_path / "code.npy", np.array([[0.0, 0.0, 7.0], [0.1, 0.0, 1.0]]))
    assert "class codes" in _file_error(tmp_path / "code.npy")
    (tmp_path / "class.csv").write_text("x_mm,y_mm,class\n0,0,L\n0.1,0,X\n")
    message = _file_error(tmp_path / "class.csv")
    assert "'X'" in message and "L, M, S, rod" in message
    (tmp_path / "header.csv").write_text("x,y\n0,0\n")
    assert "x_mm,y_mm" in _file_error(tmp_path / "header.csv")
    (tmp_path / "short.csv").write_text("x_mm,y_mm\n0,0\n0.1\n")
    assert "position" in _file_error(tmp_path / "short.csv")
    (tmp_path / "empty.npy").write_bytes(b"")
    assert "readable" in _file_error(tmp_path / "empty.npy")
    with pytest.raises(BiolabError) as exc:
        make_layout("file")
    assert "path=" in one_line_error(exc)


# --- parameter validation --------------------------------------------------------------------

@pytest.mark.parametrize("params, named, allowed", [
    ({"rings": 0}, "rings=0", "[2, 1000]"),
    ({"rings": 2.5}, "rings=2.5", "an integer"),
    ({"angles": 0}, "angles=0", "[1, 10000]"),
    ({"noise_var": -0.1}, "noise_var=-0.1", "[0.0, 1.0]"),
    ({"fov_deg": 400}, "fov_deg=400", "[1.0, 359.0]"),
    ({"seed": -1}, "seed=-1", f"[0, {2**63 - 1}]"),
])
def test_out_of_range_parameters_name_the_parameter_and_range(params, named, allowed):
    with pytest.raises(BiolabError) as exc:
        make_layout("noisy_log_polar", **params)
    message = one_line_error(exc)
    assert named in message and allowed in message


@pytest.mark.parametrize("name, params, named, allowed", [
    ("uniform", {"n": 0}, "n=0", "[1, 10000000]"),
    ("cone_density", {"n": -5}, "n=-5", "[1, 10000000]"),
    ("cone_density", {"fov_deg": 250}, "fov_deg=250", "[1.0, 200.0]"),
    ("cone_density", {"jitter": 1}, "jitter=1", "[0.0, 0.5]"),
    ("sunflower", {"n": "many"}, "n='many'", "[1, 10000000]"),
])
def test_other_layouts_validate_their_parameters(name, params, named, allowed):
    with pytest.raises(BiolabError) as exc:
        make_layout(name, **params)
    message = one_line_error(exc)
    assert named in message and allowed in message


def test_unknown_parameter_lists_the_known_ones():
    with pytest.raises(BiolabError) as exc:
        make_layout("noisy_log_polar", ring=40)
    message = one_line_error(exc)
    assert "'ring'" in message and "rings" in message and "noise_var" in message
    assert "rng" not in message  # supplied by the lab, not a user parameter


def test_unknown_layout_lists_the_known_ones():
    with pytest.raises(BiolabError) as exc:
        make_layout("noisy_logpolar")
    message = one_line_error(exc)
    assert "'noisy_logpolar'" in message
    assert all(name in message for name in ("noisy_log_polar", "uniform", "cone_density", "file"))


def test_unknown_eye_is_refused():
    with pytest.raises(BiolabError) as exc:
        make_layout("uniform", eye="middle")
    assert "left" in one_line_error(exc)


# --- third-party layouts ---------------------------------------------------------------------

def test_sunflower_plugin_file_is_discovered():
    assert "sunflower" in available_layouts()
    layout = make_layout("sunflower", n=2000)
    assert layout.n == 2000
    ecc = layout.eccentricity_deg
    assert ecc.max() == pytest.approx(83.75, abs=0.5)
    # Equal retinal area per photoreceptor: the cap out to psi holds n (1 - cos psi) / (1 - cos psi_max).
    for psi in (10.0, 30.0, 60.0):
        share = (1 - np.cos(np.radians(psi))) / (1 - np.cos(np.radians(83.75)))
        assert abs(np.sum(ecc < psi) - 2000 * share) <= 1


def test_inline_registration(fresh_registry):
    @register_layout("test_ring")
    def ring(n: int = 36, ecc_deg: float = 10.0, radius_mm: float = 12.0):
        a = np.linspace(0, 2 * np.pi, n, endpoint=False)
        return radius_mm * np.radians(ecc_deg) * np.stack([np.cos(a), np.sin(a)], axis=1)

    assert "test_ring" in available_layouts()
    layout = make_layout("test_ring", n=12, radius_mm=11.0)
    assert layout.n == 12 and layout.radius_mm == 11.0
    assert np.allclose(layout.eccentricity_deg, 10.0)
    assert layout.params == {"seed": 0, "eye": "left", "n": 12}
    with pytest.raises(BiolabError) as exc:
        register_layout("test_ring", lambda: np.zeros((1, 2)))
    assert "overwrite=True" in one_line_error(exc)
    with pytest.raises(BiolabError):
        register_layout("bad name!", ring)


def test_plugin_path_folder_is_discovered(tmp_path, monkeypatch, fresh_registry):
    folder = tmp_path / "layouts"
    folder.mkdir()
    (folder / "dot.py").write_text(
        "import numpy as np\nimport biolab\n\n"
        "@biolab.register_layout('tmp_dot')\n"
        "def dot(x_mm: float = 0.5):\n"
        "    return np.array([[x_mm, 0.0]])\n")
    monkeypatch.setenv("BIOLAB_PLUGIN_PATH", str(tmp_path))
    assert "tmp_dot" in available_layouts()
    assert "sunflower" in available_layouts()  # the lab's own folder still comes first
    assert make_layout("tmp_dot", x_mm=1.5).xy.tolist() == [[1.5, 0.0]]


def test_broken_plugin_file_gives_one_line_error(tmp_path, monkeypatch, fresh_registry):
    (tmp_path / "layouts").mkdir()
    (tmp_path / "layouts" / "broken.py").write_text("raise RuntimeError('oops')\n")
    monkeypatch.setenv("BIOLAB_PLUGIN_PATH", str(tmp_path))
    with pytest.raises(BiolabError) as exc:
        available_layouts()
    message = one_line_error(exc)
    assert "broken.py" in message and "oops" in message


def test_entry_point_is_discovered(tmp_path, monkeypatch, fresh_registry):
    module = "biolab_test_ep_layouts"
    (tmp_path / f"{module}.py").write_text(
        "import numpy as np\n\n"
        "def pair(gap_mm: float = 1.0):\n"
        "    return np.array([[-gap_mm / 2, 0.0], [gap_mm / 2, 0.0]])\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, module, raising=False)
    points = [EntryPoint(name="ep_pair", value=f"{module}:pair", group="biolab.layouts")]
    monkeypatch.setattr(biolab.registry, "entry_points",
                        lambda group: points if group == "biolab.layouts" else [])
    assert "ep_pair" in available_layouts()
    assert make_layout("ep_pair", gap_mm=2.0).xy.tolist() == [[-1.0, 0.0], [1.0, 0.0]]


def test_broken_entry_point_gives_one_line_error(monkeypatch, fresh_registry):
    points = [EntryPoint(name="ep_missing", value="no_such_biolab_module:f", group="biolab.layouts")]
    monkeypatch.setattr(biolab.registry, "entry_points",
                        lambda group: points if group == "biolab.layouts" else [])
    with pytest.raises(BiolabError) as exc:
        make_layout("ep_missing")
    message = one_line_error(exc)
    assert "ep_missing" in message and "biolab.layouts" in message
