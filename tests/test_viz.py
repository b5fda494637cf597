"""Pictures of retinas: PNG output, the drawing convention, ONV formats and the tone map."""

import struct

import numpy as np
import pytest
from matplotlib import _pylab_helpers
from matplotlib.figure import Figure

import biolab
from biolab import viz
from biolab.errors import BiolabError

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def left():
    return biolab.make_layout("noisy_log_polar", seed=0, eye="left")


@pytest.fixture(scope="module")
def right():
    return biolab.make_layout("noisy_log_polar", seed=0, eye="right")


def png_size(data: bytes) -> tuple[int, int]:
    """Width and height from a PNG's IHDR chunk, after checking the signature."""
    assert data[:8] == PNG_MAGIC
    assert data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


def quadrant_fractions(mask: np.ndarray) -> dict[str, float]:
    """Share of the True pixels of an image mask in each quadrant of the picture."""
    h, w = mask.shape
    total = mask.sum()
    return {"upper_left": mask[: h // 2, : w // 2].sum() / total,
            "upper_right": mask[: h // 2, w // 2:].sum() / total,
            "lower_left": mask[h // 2:, : w // 2].sum() / total,
            "lower_right": mask[h // 2:, w // 2:].sum() / total}


def test_figure_png_gives_png_bytes(left):
    width, height = png_size(viz.figure_png(viz.plot_layout(left)))
    assert 300 < width < 1500 and 300 < height < 1500


def test_layout_repr_png(left):
    data = left._repr_png_()
    width, height = png_size(data)
    assert width > 300 and height > 300 and len(data) > 10_000


def test_figures_stay_out_of_pyplot(left, right):
    before = _pylab_helpers.Gcf.get_num_fig_managers()
    onv = np.ones(3 * left.n)
    for fig in (viz.plot_layout(left), viz.plot_layouts(left, right), viz.plot_response(onv, left),
                viz.plot_binocular(onv, left, onv, right, style="raster")):
        assert isinstance(fig, Figure)
        png_size(viz.figure_png(fig))
    assert _pylab_helpers.Gcf.get_num_fig_managers() == before


def test_side_by_side_figures_are_wide(left, right):
    width, height = png_size(viz.figure_png(viz.plot_layouts(left, right)))
    assert width > 1.6 * height
    onv = np.ones(3 * left.n)
    width, height = png_size(viz.figure_png(viz.plot_binocular(onv, left, onv, right)))
    assert width > 1.6 * height


def test_plot_into_callers_axes(left):
    fig = Figure()
    ax = fig.add_subplot()
    assert viz.plot_layout(left, ax=ax) is fig
    assert viz.plot_response(np.ones(left.n), left, ax=ax) is fig


def test_pixel_centres_flip_x():
    x, y = viz.pixel_centres(4, 2.0)
    # Column 0 is the eye's left (+x), row 0 the top (+y).
    np.testing.assert_allclose(x, [1.5, 0.5, -0.5, -1.5])
    np.testing.assert_allclose(y, [1.5, 0.5, -0.5, -1.5])


def test_eye_left_upper_photoreceptors_light_upper_left_of_picture(left):
    x, y = left.xy[:, 0], left.xy[:, 1]
    # Viewed from behind the eye, the eye's left (+x) is the picture's left.
    for chosen, quadrant in [((x > 0) & (y > 0), "upper_left"), ((x < 0) & (y > 0), "upper_right"),
                             ((x > 0) & (y < 0), "lower_left")]:
        onv = np.tile(chosen.astype(float), 3)
        image = viz.response_image(onv, left, size=96)
        share = quadrant_fractions(image.sum(axis=2) > 2.9)
        assert share[quadrant] > 0.97, (quadrant, share)


def test_low_right_object_excites_upper_left_of_retina(left):
    # The pinhole inverts the image: a photoreceptor at p looks along -p. An object low and to
    # the eye's right (-x, -y, ahead) lights the retina's upper left (the paper's Fig. 6).
    view = -left.points() / left.radius_mm
    target = np.array([-0.5, -0.4, 1.0]) / np.linalg.norm([-0.5, -0.4, 1.0])
    sphere = (view @ target) > np.cos(np.radians(10))
    assert sphere.sum() > 20
    onv = np.concatenate([sphere, sphere, sphere]).astype(float)
    image = viz.response_image(onv, left, size=128)
    share = quadrant_fractions(image.sum(axis=2) > 2.9)
    assert share["upper_left"] == 1.0


def test_response_image_is_a_pure_deterministic_raster(left):
    onv = np.random.default_rng(0).random(3 * left.n)
    keep = onv.copy()
    first = viz.response_image(onv, left, size=64)
    assert first.shape == (64, 64, 3) and first.dtype == np.float64
    assert 0.0 <= first.min() and first.max() <= 1.0
    np.testing.assert_array_equal(first, viz.response_image(onv, left, size=64))
    np.testing.assert_array_equal(onv, keep)
    # Outside the retina's disc the raster is black; the fovea is lit.
    assert not first[0, 0].any() and not first[-1, -1].any()
    assert first[32, 32].any()


def test_mosaic_fills_the_retina(left):
    image = viz.response_image(np.ones(3 * left.n), left, size=256)
    extent = viz.response_extent(left)
    x, y = viz.pixel_centres(256, extent)
    r = np.hypot(*np.meshgrid(x, y))
    inside = r < 0.95 * np.hypot(left.xy[:, 0], left.xy[:, 1]).max()
    assert image[inside].min() > 0.999
    assert not image[r > extent].any()


def test_fixed_max_distance_leaves_gaps_in_the_periphery(left):
    image = viz.response_image(np.ones(3 * left.n), left, size=128, max_distance_mm=0.2)
    lit = image.sum(axis=2) > 0
    assert 0.0 < lit.mean() < 0.5


def test_spectral_onv_drawn_in_class_tints(left):
    layout = left.with_classes(np.arange(left.n) % 4)
    onv = np.where(layout.classes == 0, 3.0, 0.0)  # only the L cones respond
    colors = viz.onv_colors(onv, layout)
    np.testing.assert_allclose(colors[layout.classes == 0], np.tile(viz.CLASS_TINTS[0], (left.n // 4, 1)))
    assert not colors[layout.classes != 0].any()
    image = viz.response_image(onv, layout, size=64)
    assert image[..., 0].sum() > 2 * image[..., 1].sum() > 0
    for style in ("dots", "raster"):
        png_size(viz.figure_png(viz.plot_response(onv, layout, style=style)))


def test_spectral_normalisation_per_class_or_global(left):
    layout = left.with_classes(np.arange(left.n) % 4)
    onv = np.where(layout.classes == 1, 100.0, 1.0)  # M excited 100 times more than the rest
    per_class = viz.onv_colors(onv, layout)
    np.testing.assert_allclose(per_class.max(axis=1)[layout.classes == 0], viz.CLASS_TINTS[0].max())
    shared = viz.onv_colors(onv, layout, normalize="global")
    assert shared[layout.classes == 0].max() < 0.2
    np.testing.assert_allclose(shared[layout.classes == 1].max(axis=0), viz.CLASS_TINTS[1])
    np.testing.assert_allclose(viz.white_point(onv, layout), [1.0, 100.0, 1.0, 1.0])


def test_spectral_onv_without_classes_is_grey(left):
    colors = viz.onv_colors(np.ones(left.n), left)
    np.testing.assert_allclose(colors, np.tile(viz.CLASS_TINTS[3], (left.n, 1)))


@pytest.mark.parametrize("shape", [(10,), (10_801,), (3_599,), (3, 3_600), (3_600, 3)])
def test_wrong_onv_length_is_a_one_line_error(left, right, shape):
    bad = np.zeros(shape)
    calls = [lambda: viz.response_image(bad, left), lambda: viz.plot_response(bad, left),
             lambda: viz.plot_binocular(bad, left, np.zeros(3 * right.n), right),
             lambda: viz.onv_colors(bad, left)]
    for call in calls:
        with pytest.raises(BiolabError) as err:
            call()
        message = str(err.value)
        assert "\n" not in message
        assert "10800" in message and "3600" in message


def test_non_finite_onv_is_an_error(left):
    onv = np.ones(3 * left.n)
    onv[5] = np.nan
    with pytest.raises(BiolabError, match="non-finite"):
        viz.response_image(onv, left)


def test_bad_options_are_errors(left):
    onv = np.ones(3 * left.n)
    with pytest.raises(BiolabError, match="style"):
        viz.plot_response(onv, left, style="blobs")
    with pytest.raises(BiolabError, match="normalize"):
        viz.onv_colors(onv, left, normalize="max")
    with pytest.raises(BiolabError, match="white"):
        viz.onv_colors(onv, left, white=[1, 2, 3, 4])  # per-class whites are for spectral ONVs
    with pytest.raises(BiolabError, match="exposure"):
        viz.onv_colors(onv, left, exposure=0)
    with pytest.raises(BiolabError, match="RGB and spectral"):
        viz.white_point([onv, np.ones(left.n)], [left, left])


def test_srgb_encoding_matches_colour_science():
    import colour  # a hard dependency of the lab
    v = np.linspace(0.0, 1.0, 101)
    np.testing.assert_allclose(viz.srgb_encode(v), colour.cctf_encoding(v), atol=1e-12)


def test_tone_map_white_point_and_exposure(left):
    rgb = np.zeros((left.n, 3))
    rgb[:, 0] = np.linspace(0.0, 4.0, left.n)  # a red ramp, linear radiance
    onv = rgb.T.ravel()  # channel-major: R1..RN, G1..GN, B1..BN
    np.testing.assert_allclose(viz.white_point(onv, left), np.percentile(rgb[1:, 0], 99.0))
    colors = viz.onv_colors(onv, left, white=4.0)
    np.testing.assert_allclose(colors[:, 0], viz.srgb_encode(rgb[:, 0] / 4.0))
    assert not colors[:, 1:].any()
    brighter = viz.onv_colors(onv, left, white=4.0, exposure=2.0)
    np.testing.assert_allclose(brighter[:, 0], viz.srgb_encode(np.clip(rgb[:, 0] / 2.0, 0, 1)))


def test_binocular_shares_one_white_point(left, right):
    bright, dim = np.ones(3 * left.n), np.full(3 * right.n, 0.25)
    white = viz.white_point([bright, dim], [left, right])
    assert white == 1.0
    assert viz.onv_colors(dim, right, white=white).max() < viz.onv_colors(dim, right).max()


def test_save_png(tmp_path, left):
    path = viz.save_png(viz.plot_layout(left), tmp_path / "layout.png")
    png_size(path.read_bytes())
    with pytest.raises(BiolabError, match="does not exist"):
        viz.save_png(viz.plot_layout(left), tmp_path / "missing" / "layout.png")


def test_layout_with_classes_and_explicit_rings(left):
    layout = left.with_classes(np.arange(left.n) % 4)
    png_size(viz.figure_png(viz.plot_layout(layout, rings_deg=(10, 45))))
    with pytest.raises(BiolabError, match="rings_deg"):
        viz.plot_layout(layout, rings_deg=(-5,))
