"""The "synthetic vision" baseline: a Cartesian grid with uniform sampling of the retina.

Conventional cameras sample a rectangular pixel grid; the paper contrasts its foveated retina
with such uniform sampling. This layout puts a square grid on the flattened retina (equal area
per photoreceptor on that map; on the sphere the area shrinks by ``sin(psi) / psi``, to 0.68 at
83.75°) and keeps the ``n`` grid points nearest the fovea, so it has exactly ``n``
photoreceptors in a disc that reaches half the field of view.
"""

from __future__ import annotations

import numpy as np

from ...errors import check_range
from ..registry import register_layout


@register_layout("uniform")
def uniform(n: int = 3600, fov_deg: float = 167.5, radius_mm: float = 12.0):
    """``n`` photoreceptors on a square grid filling a disc of eccentricity ``fov_deg / 2``.

    Parameters
    ----------
    n:
        Number of photoreceptors, in [1, 10_000_000].
    fov_deg:
        Full field of view in degrees, in [1, 359].
    """
    owner = "layout 'uniform'"
    n = check_range(owner, "n", n, 1, 10_000_000, integer=True)
    fov_deg = check_range(owner, "fov_deg", fov_deg, 1.0, 359.0)
    r_max = radius_mm * np.radians(fov_deg / 2)
    spacing = r_max * np.sqrt(np.pi / n)
    half = int(np.ceil(r_max / spacing)) + 2
    # Offsetting the grid by half a step keeps the fovea between four photoreceptors, as a
    # camera's optical axis falls between pixels of an even-sized sensor.
    g = (np.arange(-half, half) + 0.5) * spacing
    gx, gy = np.meshgrid(g, g)
    xy = np.stack([gx.ravel(), gy.ravel()], axis=1)
    order = np.lexsort((xy[:, 0], xy[:, 1], np.round(np.hypot(xy[:, 0], xy[:, 1]), 9)))
    keep = np.sort(order[:n])  # row-major order, like a camera's pixels
    return xy[keep]
