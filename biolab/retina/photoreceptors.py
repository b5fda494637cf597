"""Photoreceptor classes: which cone (or rod) each photoreceptor is, and their spectra.

Classes
-------
:func:`assign_classes` draws each photoreceptor's class independently from a seeded generator,
following ISETBio's defaults: L:M:S = 0.6:0.3:0.1, and no S cones in the S-cone-free foveola
(radius 0.15 deg), whose photoreceptors are L or M in the L:M ratio. The whole layout therefore
holds slightly fewer S cones than 10%, as a human retina does.

Rods are off by default: the lab's layouts place "photoreceptors" at cone-like densities, and a
human retina's ~20 rods per cone outside the fovea would swamp them. ``rod_fraction`` makes each
photoreceptor outside the rod-free zone a rod with that probability (the rest are cones in the
L:M:S ratio). The rod-free zone is 0.35 mm across on the human retina, 1.25 deg (Curcio et al.
1990), so its default radius is 0.625 deg. A constant fraction is a coarse stand-in for the
real rod:cone ratio, which climbs from 0 at the zone's edge to ~20 a few mm out; give measured
classes with the ``file`` layout where that matters.

Spectra
-------
:func:`spectral_sensitivities` gives the Stockman & Sharpe (2000) 2-degree cone fundamentals for
L, M and S and the CIE 1951 scotopic luminous efficiency function for rods, from colour-science.
Both are energy-based (sensitivity per unit radiant power, not per photon) and normalised so
each curve's peak on its native 1 nm grid is exactly 1; L peaks at 570 nm, M at 543 nm, S at
442 nm, rods at 507 nm in these energy units (566, 541, 441 nm in quanta for the cones).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from ..errors import BiolabError, check_range
from .layout import CLASSES, RetinaLayout

_L, _M, _S, _ROD = (CLASSES.index(c) for c in ("L", "M", "S", "rod"))

#: Radius of the human rod-free zone in degrees (0.35 mm, 1.25 deg across; Curcio et al. 1990).
ROD_FREE_DEG = 0.625

_CONE_KEY = "Stockman & Sharpe 2 Degree Cone Fundamentals"
_ROD_KEY = "CIE 1951 Scotopic Standard Observer"


def assign_classes(layout: RetinaLayout, lms_ratio=(0.6, 0.3, 0.1), *, foveola_deg: float = 0.15,
                   rod_fraction: float = 0.0, rod_free_deg: float = ROD_FREE_DEG,
                   seed: int | np.random.Generator = 0) -> RetinaLayout:
    """A copy of ``layout`` with each photoreceptor given a class (L, M, S or rod).

    A layout that already has classes (e.g. read from a file) is returned unchanged.

    Parameters
    ----------
    layout:
        The layout to classify.
    lms_ratio:
        Relative proportions of L, M and S cones, non-negative with a positive sum (ISETBio's
        0.6:0.3:0.1 by default); normalised internally.
    foveola_deg:
        Radius in degrees of retinal eccentricity of the S-cone-free foveola, in [0, 90].
    rod_fraction:
        Probability, in [0, 1], that a photoreceptor outside the rod-free zone is a rod.
    rod_free_deg:
        Radius in degrees of the rod-free zone, in [0, 90].
    seed:
        Seed in [0, 2**63) of the generator that draws the classes, or a
        :class:`numpy.random.Generator` to draw from.

    Returns
    -------
    RetinaLayout
        ``layout.with_classes(codes)``, codes indexing :data:`~biolab.retina.layout.CLASSES`.
    """
    if not isinstance(layout, RetinaLayout):
        raise BiolabError(f"assign_classes needs a RetinaLayout, not {type(layout).__name__}; "
                          f"make one with biolab.make_layout")
    owner = "assign_classes"
    p = _lms_probabilities(lms_ratio)
    foveola_deg = check_range(owner, "foveola_deg", foveola_deg, 0.0, 90.0)
    rod_fraction = check_range(owner, "rod_fraction", rod_fraction, 0.0, 1.0)
    rod_free_deg = check_range(owner, "rod_free_deg", rod_free_deg, 0.0, 90.0)
    if not isinstance(seed, np.random.Generator):
        seed = check_range(owner, "seed", seed, 0, 2**63 - 1, integer=True)
    if foveola_deg > 0 and p[_L] + p[_M] == 0:
        raise BiolabError(f"{owner}: lms_ratio={tuple(lms_ratio)!r} has no L or M cones for the "
                          f"S-cone-free foveola; give L or M a positive share or set foveola_deg=0")
    if layout.classes is not None:
        return layout
    rng = np.random.default_rng(seed)
    ecc = layout.eccentricity_deg
    in_foveola = ecc < foveola_deg
    u = rng.random(layout.n)
    codes = np.searchsorted(np.cumsum(p)[:-1], u, side="right")  # L, M, S are codes 0, 1, 2
    # An S draw inside the foveola becomes L or M in their ratio from the rest of the same draw,
    # so that a wider foveola changes only the S cones it covers.
    s_free = in_foveola & (codes == _S)
    rest = (u[s_free] - p[_L] - p[_M]) / p[_S]  # empty, not a division by zero, when S is 0
    codes[s_free] = np.where(rest * (p[_L] + p[_M]) < p[_L], _L, _M)
    rod_draw = rng.random(layout.n)
    codes = np.where((ecc >= rod_free_deg) & (rod_draw < rod_fraction), _ROD, codes)
    return layout.with_classes(codes)


def _lms_probabilities(lms_ratio) -> np.ndarray:
    try:
        values = [float(v) for v in lms_ratio]
    except (TypeError, ValueError):
        values = []
    if len(values) != 3 or not all(np.isfinite(values)):
        raise BiolabError(f"assign_classes: lms_ratio={lms_ratio!r} is not three numbers; "
                          f"allowed: (L, M, S) >= 0 with a positive sum, e.g. (0.6, 0.3, 0.1)")
    if min(values) < 0 or sum(values) <= 0:
        raise BiolabError(f"assign_classes: lms_ratio={tuple(lms_ratio)!r} is out of range; "
                          f"allowed: (L, M, S) >= 0 with a positive sum, e.g. (0.6, 0.3, 0.1)")
    return np.asarray(values) / sum(values)


@lru_cache(maxsize=None)
def _native() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    # colour-science takes a second to import; only spectral work pays for it.
    import colour

    cones = colour.MSDS_CMFS[_CONE_KEY]
    rod = colour.SDS_LEFS[_ROD_KEY]
    curves = {c: (cones.wavelengths, cones.values[:, i]) for i, c in enumerate(("L", "M", "S"))}
    curves["rod"] = (rod.wavelengths, rod.values)
    return {c: _frozen(np.array(wl, dtype=float), np.array(v, dtype=float) / np.max(v))
            for c, (wl, v) in curves.items()}


@lru_cache(maxsize=32)
def _resampled(wavelengths: tuple[float, ...]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    wl = np.asarray(wavelengths)
    return {c: _frozen(wl.copy(), np.interp(wl, w, v, left=0.0, right=0.0))
            for c, (w, v) in _native().items()}


def _frozen(*arrays):
    for a in arrays:
        a.setflags(write=False)
    return arrays


def spectral_sensitivities(wavelengths=None) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Spectral sensitivities of the photoreceptor classes.

    Parameters
    ----------
    wavelengths:
        Wavelengths in nm to sample at (linear interpolation, 0 outside a curve's tabulated
        range), or ``None`` for each curve's native 1 nm grid (390-830 nm for the cones,
        380-780 nm for rods).

    Returns
    -------
    dict
        ``{'L' | 'M' | 'S' | 'rod': (wavelengths_nm, values)}``, read-only arrays; energy-based
        sensitivities normalised to a peak of 1 on the native grid (see the module docstring).
    """
    if wavelengths is None:
        return dict(_native())
    wl = np.asarray(wavelengths, dtype=float).ravel()
    if wl.size == 0 or not np.isfinite(wl).all() or wl.min() <= 0:
        raise BiolabError("spectral_sensitivities: wavelengths must be positive finite numbers in nm")
    return dict(_resampled(tuple(wl.tolist())))


def sensitivity_integral(cls: str) -> float:
    """Integral of a class's sensitivity curve over wavelength, in nm (trapezoid rule).

    Parameters
    ----------
    cls:
        ``'L'``, ``'M'``, ``'S'`` or ``'rod'``.

    Returns
    -------
    float
        ``∫ s(λ) dλ`` on the curve's native 1 nm grid: the response of a photoreceptor of
        that class to an equal-energy spectrum of unit radiance per nm.
    """
    curves = _native()
    if cls not in curves:
        raise BiolabError(f"unknown photoreceptor class {cls!r}; known classes: {', '.join(CLASSES)}")
    wl, values = curves[cls]
    return float(np.trapezoid(values, wl))
