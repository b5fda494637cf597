"""The paper's log-polar retina (equation 1), with and without its noise.

The paper places 3,600 photoreceptors at ``d_k = e^rho_j (cos a_i, sin a_i) + N(0, 0.0025)`` for
rings ``rho_j = 1 … 40`` and angles ``a_i = 0°, 4°, …, 356°``. Read literally ``e^40`` is no
length, so the lab keeps the equation's form — ring radii in geometric progression, which is
what makes it log-polar — and fixes the scale by two anatomical anchors:

* the innermost ring sits at retinal eccentricity ``fovea_deg`` (0.5°, inside the human
  foveola, radius ~0.6°), so the fovea holds the densest sampling;
* the outermost ring sits at half the field of view, ``fov_deg / 2`` (83.75° for the paper's
  167.5°).

So ring ``j`` lies at eccentricity ``psi_j = psi_1 * exp(lambda * (j - 1))`` with
``lambda = ln(psi_rings / psi_1) / (rings - 1)`` (0.131 per ring for the defaults: 13 of the 40
rings fall within the 2.5° fovea), at arc length ``radius_mm * psi_j`` on the flattened retina.
The noise is added in millimetres on the flattened retina (variance ``noise_var`` mm², i.e.
a standard deviation of 50 µm ≈ 0.24°): it scrambles the foveal rings, where neighbours are a few
µm apart, and leaves the periphery's ring structure intact.
"""

from __future__ import annotations

import numpy as np

from ...errors import check_range
from ..registry import register_layout


def _log_polar(rings, angles, fovea_deg, fov_deg, radius_mm, owner):
    rings = check_range(owner, "rings", rings, 2, 1000, integer=True)
    angles = check_range(owner, "angles", angles, 1, 10000, integer=True)
    fov_deg = check_range(owner, "fov_deg", fov_deg, 1.0, 359.0)
    fovea_deg = check_range(owner, "fovea_deg", fovea_deg, 1e-3, fov_deg / 2 - 1e-3)
    psi = np.radians(np.geomspace(fovea_deg, fov_deg / 2, rings))
    alpha = np.radians(np.arange(angles) * 360.0 / angles)
    r = radius_mm * np.repeat(psi, angles)
    a = np.tile(alpha, rings)
    xy = np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
    return xy, np.repeat(np.arange(1, rings + 1), angles)


@register_layout("log_polar")
def log_polar(rings: int = 40, angles: int = 90, fovea_deg: float = 0.5, fov_deg: float = 167.5,
              radius_mm: float = 12.0):
    """Log-polar rings without noise: ``rings × angles`` photoreceptors (3,600 by default).

    Parameters
    ----------
    rings:
        Number of rings (the paper's 40), in [2, 1000].
    angles:
        Photoreceptors per ring (the paper's 90, 4° steps), in [1, 10000].
    fovea_deg:
        Retinal eccentricity of the innermost ring, degrees.
    fov_deg:
        Full field of view; the outermost ring lies at ``fov_deg / 2``.
    """
    xy, ring = _log_polar(rings, angles, fovea_deg, fov_deg, radius_mm, "layout 'log_polar'")
    return {"xy": xy, "rings": ring}


@register_layout("noisy_log_polar")
def noisy_log_polar(rng, rings: int = 40, angles: int = 90, fovea_deg: float = 0.5,
                    fov_deg: float = 167.5, noise_var: float = 0.0025, radius_mm: float = 12.0):
    """The paper's retina: log-polar rings plus IID Gaussian noise of variance ``noise_var`` mm².

    Parameters are those of ``log_polar`` plus ``noise_var`` in [0, 1] mm² (the paper's
    0.0025). The noise comes from the generator of ``(seed, eye)``: the two eyes differ.
    """
    owner = "layout 'noisy_log_polar'"
    noise_var = check_range(owner, "noise_var", noise_var, 0.0, 1.0)
    xy, ring = _log_polar(rings, angles, fovea_deg, fov_deg, radius_mm, owner)
    xy = xy + rng.normal(0.0, np.sqrt(noise_var), size=xy.shape)
    return {"xy": xy, "rings": ring}
