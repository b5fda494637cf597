"""A retina whose photoreceptor density follows human cone density (``cone_density`` layout).

Density model
-------------
Human cone density on the retina, per mm², as a function of retinal distance ``r`` (mm) from
the foveal centre, is modelled by a smooth fall-off to a peripheral floor::

    rho(r) = rho_inf + (rho_0 - rho_inf) / (1 + (r / a)**b)

    rho_0   = 199,000 cones/mm²   Curcio et al. 1990's mean peak foveal density
    rho_inf =   3,180 cones/mm²   the far-peripheral floor
    a       = 0.116 mm            where the excess over the floor has halved
    b       = 1.14

``rho_inf``, ``a`` and ``b`` are a least-squares fit (in log density, ``rho_0`` held fixed) to
the mean over the four meridians of Curcio et al. 1990's Fig. 6 as tabulated by Watson 2014,
0-18 mm. The fit stays within 6% of that mean everywhere on that range; it falls 10.7× from the
centre to 1 mm, as Curcio reports (~10×), gives ~4,400 cones/mm² at 10 mm, and integrates to
about 4.8 million cones over a retina of radius 11 mm out to 100 deg, close to Curcio's mean of
4.6 million. It leaves out the meridian asymmetry (nasal is denser than temporal) and the rise
near the ora serrata.

Degrees and millimetres
-----------------------
Watson 2014 gives retinal distance from visual eccentricity ``d`` in degrees::

    r(d) = 0.268 d + 0.0003427 d² - 8.3309e-6 d³   (mm)

so the density per square degree of visual field is ``rho(r(d)) * (dr/dd)²``
(:func:`cone_density_per_deg2`). The formula is valid to 100 deg (its slope turns negative
past 118 deg), which bounds this layout's field of view to 200 deg.

Placement
---------
The lab's eye sees through a pinhole at its centre, so a photoreceptor at retinal eccentricity
``psi`` samples visual eccentricity ``psi``. The layout gives it the human density of that
eccentricity: photoreceptors per steradian proportional to ``rho(r(d)) * (dr/dd)²`` with
``d = degrees(psi)``. On the sphere the area between ``psi`` and ``psi + dpsi`` is proportional to
``sin(psi) dpsi``, so the cumulative count is ``C(psi) ∝ ∫ rho(r(d)) (dr/dd)² sin(psi) dpsi``. The
``k``-th of ``n`` photoreceptors (``k = 0 … n-1``) sits at ``psi_k = C⁻¹((k + 1/2) / n)``, at arc
length ``radius_mm * psi_k`` on the flattened (azimuthal-equidistant) retina, with the
golden-angle polar angle ``k * pi (3 - sqrt 5)`` of Vogel's sunflower spiral: each photoreceptor
owns an equal share of the expected count, and neighbours interleave without rings or spokes.
An optional jitter (a fraction of the local hexagonal spacing) from the ``(seed, eye)``
generator roughens the spiral into a mosaic that differs between the eyes.

References: Curcio, Sloan, Kalina & Hendrickson 1990, J. Comp. Neurol. 292:497-523;
Watson 2014, J. Vision 14(7):15; Vogel 1979, Math. Biosci. 44:179-189.
"""

from __future__ import annotations

import numpy as np

from ...errors import BiolabError, check_range
from ..registry import register_layout

#: Constants of the density model (see the module docstring).
RHO_0_PER_MM2 = 199_000.0
RHO_INF_PER_MM2 = 3_180.0
A_MM = 0.116
B = 1.14

#: Watson 2014's coefficients of r(d) = c1 d + c2 d² + c3 d³ (mm, d in degrees).
_WATSON = (0.268, 0.0003427, -8.3309e-6)

#: Largest eccentricity (deg) for which Watson's formula is used.
MAX_ECC_DEG = 100.0

_GOLDEN_ANGLE = np.pi * (3.0 - np.sqrt(5.0))


def human_retinal_mm(ecc_deg):
    """Retinal distance from the foveal centre (mm) of a human eye at visual eccentricity ``ecc_deg``.

    Parameters
    ----------
    ecc_deg:
        Visual eccentricity in degrees, scalar or array, in [0, 100].

    Returns
    -------
    numpy.ndarray or float
        Watson 2014's ``0.268 d + 0.0003427 d² - 8.3309e-6 d³``.
    """
    d = np.asarray(ecc_deg, dtype=float)
    c1, c2, c3 = _WATSON
    return d * (c1 + d * (c2 + d * c3))


def human_retinal_mm_per_deg(ecc_deg):
    """Derivative ``dr/dd`` of :func:`human_retinal_mm` (mm per degree)."""
    d = np.asarray(ecc_deg, dtype=float)
    c1, c2, c3 = _WATSON
    return c1 + d * (2.0 * c2 + d * 3.0 * c3)


def human_eccentricity_deg(r_mm):
    """Visual eccentricity (deg) of retinal distance ``r_mm``; the inverse of :func:`human_retinal_mm`.

    Parameters
    ----------
    r_mm:
        Retinal distance from the foveal centre in mm, scalar or array, in
        [0, ``human_retinal_mm(100)``] (21.9 mm).

    Returns
    -------
    numpy.ndarray or float
        Eccentricity in degrees.
    """
    r = np.asarray(r_mm, dtype=float)
    r_max = float(human_retinal_mm(MAX_ECC_DEG))
    if not np.all((r >= 0) & (r <= r_max)):
        raise BiolabError(f"human_eccentricity_deg: r_mm must lie in [0, {r_max:.4g}] mm "
                          f"(Watson 2014's formula holds to {MAX_ECC_DEG:g} deg)")
    # Newton's method from the linear term converges in a few steps: the cubic is smooth and
    # its slope stays above 0.15 mm/deg on [0, 100] deg.
    d = r / _WATSON[0]
    for _ in range(20):
        step = (human_retinal_mm(d) - r) / human_retinal_mm_per_deg(d)
        d = d - step
        if np.all(np.abs(step) < 1e-12):
            break
    return d


def cone_density_per_mm2(r_mm):
    """Mean human cone density (cones/mm²) at retinal distance ``r_mm`` from the foveal centre.

    Parameters
    ----------
    r_mm:
        Retinal distance in mm, scalar or array, >= 0.

    Returns
    -------
    numpy.ndarray or float
        ``rho_inf + (rho_0 - rho_inf) / (1 + (r / a)**b)`` with the constants of the module
        docstring (199,000 at the centre, ~18,700 at 1 mm, 3,180 far out).
    """
    r = np.asarray(r_mm, dtype=float)
    return RHO_INF_PER_MM2 + (RHO_0_PER_MM2 - RHO_INF_PER_MM2) / (1.0 + (r / A_MM) ** B)


def cone_density_per_deg2(ecc_deg):
    """Mean human cone density (cones/deg² of visual field) at eccentricity ``ecc_deg``.

    Parameters
    ----------
    ecc_deg:
        Visual eccentricity in degrees, scalar or array, in [0, 100].

    Returns
    -------
    numpy.ndarray or float
        ``cone_density_per_mm2(r(d)) * (dr/dd)²`` with Watson 2014's ``r(d)``.
    """
    return cone_density_per_mm2(human_retinal_mm(ecc_deg)) * human_retinal_mm_per_deg(ecc_deg) ** 2


def _eccentricity_quantiles(u, psi_max):
    """Eccentricities (rad) at which the cumulative photoreceptor fraction reaches ``u``."""
    # A grid that is quadratic in psi resolves the steep foveal peak; interpolating psi against
    # sqrt(C) is exact for a locally constant density, as in Vogel's spiral.
    psi = psi_max * np.linspace(0.0, 1.0, 8193) ** 2
    f = cone_density_per_deg2(np.degrees(psi)) * np.sin(psi)
    cdf = np.concatenate([[0.0], np.cumsum(0.5 * (f[1:] + f[:-1]) * np.diff(psi))])
    return np.interp(np.sqrt(u * cdf[-1]), np.sqrt(cdf), psi), cdf[-1]


@register_layout("cone_density")
def cone_density(rng, n: int = 3600, fov_deg: float = 167.5, jitter: float = 0.0,
                 radius_mm: float = 12.0):
    """``n`` photoreceptors whose density versus eccentricity follows human cone density.

    Parameters
    ----------
    n:
        Number of photoreceptors, in [1, 10_000_000].
    fov_deg:
        Full field of view in degrees, in [1, 200]; the outermost photoreceptors lie at
        ``fov_deg / 2``.
    jitter:
        Standard deviation of a random displacement of each photoreceptor, per coordinate, as a
        fraction of the local hexagonal spacing ``sqrt(2 / (sqrt(3) rho))``, in [0, 0.5]. The
        default 0 gives the exact spiral, the same for both eyes and every seed.

    Returns
    -------
    dict
        ``xy``: (n, 2) positions in mm on the flattened retina.
    """
    owner = "layout 'cone_density'"
    n = check_range(owner, "n", n, 1, 10_000_000, integer=True)
    fov_deg = check_range(owner, "fov_deg", fov_deg, 1.0, 2 * MAX_ECC_DEG)
    jitter = check_range(owner, "jitter", jitter, 0.0, 0.5)
    psi_max = np.radians(fov_deg / 2)
    k = np.arange(n)
    psi, total = _eccentricity_quantiles((k + 0.5) / n, psi_max)
    a = k * _GOLDEN_ANGLE
    radial = np.stack([np.cos(a), np.sin(a)], axis=1)
    xy = (radius_mm * psi)[:, None] * radial
    if jitter > 0:
        # Photoreceptors per mm² of this sphere: n times the model's share of a steradian,
        # over radius_mm² mm² per steradian.
        per_sr = n * cone_density_per_deg2(np.degrees(psi)) / (2 * np.pi * total)
        spacing = np.sqrt(2.0 / (np.sqrt(3.0) * per_sr / radius_mm**2))
        # The flattened map stretches tangential distances by psi / sin(psi); scaling that
        # component keeps the jitter isotropic on the sphere.
        stretch = 1.0 / np.sinc(psi / np.pi)
        tangential = np.stack([-np.sin(a), np.cos(a)], axis=1)
        g = jitter * spacing[:, None] * rng.normal(0.0, 1.0, size=(n, 2))
        xy = xy + g[:, :1] * radial + (g[:, 1:] * stretch[:, None]) * tangential
    return {"xy": xy}
