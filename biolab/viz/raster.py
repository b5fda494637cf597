"""A response map as a raster: the flattened retina resampled onto a square pixel grid.

Drawing convention
------------------
Retinas are drawn as seen from *behind* the eye, looking forward along the gaze. The picture's
horizontal axis points to the eye's right, which is ``-x`` in the eye frame (+x is the eye's
left), and its vertical axis is ``+y``. So image column index decreases with ``x`` and row index
decreases with ``y``; the eye's left and up land on the picture's left and top. With the
default pinhole at the eye's centre the retinal image is inverted, so an object low and to the
right in the visual field lights the upper left of the picture (the paper's Figs. 6-7).

Each pixel takes the colour of its nearest photoreceptor (a Voronoi mosaic) if that photoreceptor
is within its *reach*, else black. A single reach cannot suit a foveated retina, whose spacing
grows from microns at the fovea to millimetres at the periphery, so by default each
photoreceptor reaches ``0.9`` times the distance to its 6th nearest neighbour, and at least 1.5
pixel diagonals: that closes the mosaic inside the sampled disc of the built-in layouts (bar a
rare pixel at 1024² and above) and ends it about one spacing beyond the outermost photoreceptors.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from ..errors import check_range
from ..retina.layout import RetinaLayout
from .tonemap import onv_colors

#: The default reach is REACH_SCALE times the distance to the REACH_NEIGHBOUR-th nearest neighbour.
REACH_NEIGHBOUR = 6
REACH_SCALE = 0.9
#: ... and at least PIXEL_FLOOR pixel diagonals in a raster.
PIXEL_FLOOR = 1.5


def photoreceptor_reach(layout: RetinaLayout, max_distance_mm: float | None = None) -> np.ndarray:
    """How far (mm on the flattened retina) each photoreceptor's colour extends in a raster.

    Parameters
    ----------
    layout:
        The retina.
    max_distance_mm:
        One reach for all photoreceptors; ``None`` adapts it to the local spacing (see the
        module docstring; :func:`response_image` also raises it to its pixel floor).

    Returns
    -------
    np.ndarray
        (N,) reach in mm.
    """
    if max_distance_mm is not None:
        reach = check_range("response_image", "max_distance_mm", max_distance_mm, 1e-9, None)
        return np.full(layout.n, reach)
    if layout.n == 1:
        # No neighbours to measure a spacing from: show the lone photoreceptor as a 1-degree disc.
        return np.full(1, layout.radius_mm * np.radians(1.0))
    k = min(REACH_NEIGHBOUR, layout.n - 1)
    dist, _ = cKDTree(layout.xy).query(layout.xy, k=k + 1)
    return REACH_SCALE * dist[:, k]


def response_extent(layout: RetinaLayout, max_distance_mm: float | None = None) -> float:
    """Half-width (mm) of the square that :func:`response_image` covers by default.

    It is the farthest any photoreceptor's colour reaches from the fovea, plus a 2% border, so
    the whole mosaic fits and nothing is cropped.

    Parameters
    ----------
    layout, max_distance_mm:
        As for :func:`photoreceptor_reach`.

    Returns
    -------
    float
        ``E`` such that the image spans ``x, y`` in ``[-E, E]`` mm.
    """
    return _extent(layout, photoreceptor_reach(layout, max_distance_mm))


def _extent(layout: RetinaLayout, reach: np.ndarray) -> float:
    # A 2% border keeps the mosaic's outermost cells off the picture's frame.
    return 1.02 * float(np.max(np.hypot(layout.xy[:, 0], layout.xy[:, 1]) + reach))


def pixel_centres(size: int, extent_mm: float) -> tuple[np.ndarray, np.ndarray]:
    """Eye-frame coordinates (mm) of the pixel centres of a ``size`` × ``size`` response image.

    Parameters
    ----------
    size:
        Pixels per side.
    extent_mm:
        Half-width ``E`` of the square, which spans ``[-E, E]`` in both ``x`` and ``y``.

    Returns
    -------
    x : np.ndarray
        (size,) ``x`` of each column, decreasing (column 0 is the eye's left).
    y : np.ndarray
        (size,) ``y`` of each row, decreasing (row 0 is the top).
    """
    ascending = (np.arange(size) + 0.5) * (2.0 * extent_mm / size) - extent_mm
    return ascending[::-1].copy(), ascending[::-1].copy()


def response_image(onv, layout: RetinaLayout, size: int = 256, *, extent_mm: float | None = None,
                   max_distance_mm: float | None = None, white=None, exposure: float = 1.0,
                   percentile: float = 99.0, normalize: str = "class") -> np.ndarray:
    """The response map of an ONV as an RGB raster (drawing convention in the module docstring).

    A pure, deterministic function of its inputs, so it serves image reference tests.

    Parameters
    ----------
    onv:
        ``3 * N`` RGB values (channel-major) or ``N`` spectral values of ``layout``.
    layout:
        The retina the ONV was sampled on.
    size:
        Pixels per side, in [1, 8192].
    extent_mm:
        Half-width of the square drawn (mm on the flattened retina); ``None`` fits the whole
        mosaic (:func:`response_extent`). Smaller values zoom onto the fovea.
    max_distance_mm:
        A fixed reach for every photoreceptor; ``None`` adapts it to the local spacing.
    white, exposure, percentile, normalize:
        The tone map (:func:`biolab.viz.onv_colors`).

    Returns
    -------
    np.ndarray
        (size, size, 3) float64 sRGB values in [0, 1]; black where no photoreceptor reaches.
    """
    colors = onv_colors(onv, layout, white=white, exposure=exposure, percentile=percentile,
                        normalize=normalize)
    size = check_range("response_image", "size", size, 1, 8192, integer=True)
    reach = photoreceptor_reach(layout, max_distance_mm)
    if extent_mm is None:
        extent_mm = _extent(layout, reach)
    else:
        extent_mm = check_range("response_image", "extent_mm", extent_mm, 1e-9, None)
    if max_distance_mm is None:
        # Where photoreceptors are closer than a couple of pixels the raster cannot resolve them,
        # and a one-pixel gap between noisy neighbours is aliasing, not a hole in the retina.
        reach = np.maximum(reach, PIXEL_FLOOR * np.sqrt(2.0) * 2.0 * extent_mm / size)
    xs, ys = pixel_centres(size, extent_mm)
    gx, gy = np.meshgrid(xs, ys)
    dist, nearest = cKDTree(layout.xy).query(np.stack([gx.ravel(), gy.ravel()], axis=1))
    lit = dist <= reach[nearest]
    image = np.zeros((size * size, 3))
    image[lit] = colors[nearest[lit]]
    return image.reshape(size, size, 3)
