"""From an ONV's linear values to display colours: format checks, white points and the tone map.

ONV formats
-----------
RGB
    ``3 * N`` values, channel-major ``[R1..RN, G1..GN, B1..BN]``; ``onv.reshape(3, N).T`` gives
    each photoreceptor's (R, G, B).
Spectral
    ``N`` values, each photoreceptor's excitation of its own class (``layout.classes``: L, M, S
    or rod). It is drawn tinted by class (:data:`CLASS_TINTS`); a layout without classes is drawn
    grey, like rods.

Tone map
--------
Values are linear radiance (or excitation) with no natural scale, so each is divided by a white
point, multiplied by ``exposure``, clipped to [0, 1] and encoded with the sRGB transfer function
(IEC 61966-2-1, the same curve as ``colour.cctf_encoding``; written out here so pictures do not
pay colour-science's import time). The automatic white point is the ``percentile``-th percentile
of the *positive* values: a scene that is mostly black background still gets its objects exposed
to near white, and a few specular highlights above the percentile clip instead of darkening
everything else.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..errors import BiolabError, check_range
from ..retina.layout import CLASSES, RetinaLayout

#: Display tints of the classes in a spectral response map (sRGB, on black): L red, M green,
#: S blue, rod grey. Softened from pure primaries so S stays visible on a black background.
CLASS_TINTS = np.array([[1.00, 0.25, 0.18],
                        [0.30, 1.00, 0.30],
                        [0.35, 0.55, 1.00],
                        [0.80, 0.80, 0.80]])

#: Class index used for the photoreceptors of a layout without classes (drawn grey).
_ROD = CLASSES.index("rod")

NORMALIZE = ("class", "global")


def check_onv(onv, layout: RetinaLayout) -> tuple[np.ndarray, str]:
    """Validate an ONV against its layout.

    Parameters
    ----------
    onv:
        Array-like of ``3 * N`` (RGB) or ``N`` (spectral) finite values.
    layout:
        The retina the ONV was sampled on (``N = layout.n``).

    Returns
    -------
    values : np.ndarray
        The ONV as a 1-D float64 array.
    kind : str
        ``"rgb"`` or ``"spectral"``.

    Raises
    ------
    BiolabError
        If the ONV is not 1-D, has the wrong length or holds non-finite values.
    """
    if not isinstance(layout, RetinaLayout):
        raise BiolabError(f"expected a RetinaLayout to draw the ONV on, got {type(layout).__name__}")
    values = np.asarray(onv, dtype=np.float64)
    n = layout.n
    expected = f"{3 * n} values (RGB, 3*N) or {n} (spectral, N) for layout {layout.name!r} of N={n}"
    if values.ndim != 1:
        # A (3, N) or (N, 3) array would flatten to either order; refusing it keeps the
        # channel-major contract unambiguous.
        raise BiolabError(f"an ONV must be a flat array of {expected}; got shape {values.shape}")
    if len(values) == 3 * n:
        kind = "rgb"
    elif len(values) == n:
        kind = "spectral"
    else:
        raise BiolabError(f"ONV has {len(values)} values; expected {expected}")
    bad = int(np.count_nonzero(~np.isfinite(values)))
    if bad:
        raise BiolabError(f"ONV has {bad} non-finite values (NaN or inf); cannot draw it")
    return values, kind


def srgb_encode(linear: np.ndarray) -> np.ndarray:
    """The sRGB transfer function (IEC 61966-2-1) of linear values in [0, 1].

    Parameters
    ----------
    linear:
        Linear values, already clipped to [0, 1].

    Returns
    -------
    np.ndarray
        Display-encoded values in [0, 1], the same shape.
    """
    linear = np.asarray(linear, dtype=np.float64)
    return np.where(linear <= 0.0031308, 12.92 * linear,
                    1.055 * np.power(np.maximum(linear, 0.0031308), 1 / 2.4) - 0.055)


def tone_map(values: np.ndarray, white, exposure: float = 1.0) -> np.ndarray:
    """Linear values to display values: ``srgb_encode(clip(exposure * values / white, 0, 1))``.

    Parameters
    ----------
    values:
        Linear values, any shape.
    white:
        White point, broadcastable against ``values``; must be positive.
    exposure:
        Multiplier applied after dividing by the white point (2 is one stop brighter).

    Returns
    -------
    np.ndarray
        Display values in [0, 1], float64.
    """
    return srgb_encode(np.clip(exposure * np.asarray(values, np.float64) / white, 0.0, 1.0))


def _percentile_white(values: np.ndarray, percentile: float) -> float:
    positive = values[values > 0]
    # An all-black response has nothing to expose; any positive white keeps it black.
    return float(np.percentile(positive, percentile)) if positive.size else 1.0


def white_point(onvs, layouts, *, percentile: float = 99.0, normalize: str = "class"):
    """The automatic white point of one or more ONVs of the same kind, shared between them.

    Pass both eyes' ONVs (or all frames of a sequence) to draw them on one brightness scale.

    Parameters
    ----------
    onvs, layouts:
        An ONV and its layout, or equal-length sequences of them.
    percentile:
        Percentile of the positive values taken as white, in (0, 100].
    normalize:
        For spectral ONVs: ``"class"`` gives each class (L, M, S, rod) its own white point, so
        each class spans its full tint whatever its absolute sensitivity; ``"global"`` uses one
        white point for all classes, keeping their relative excitations. Ignored for RGB.

    Returns
    -------
    float or np.ndarray
        A float for RGB ONVs and ``normalize="global"``; a (4,) array of per-class white points
        (L, M, S, rod) for spectral ONVs with ``normalize="class"``.

    Raises
    ------
    BiolabError
        If the ONVs mix RGB and spectral, or an argument is invalid.
    """
    if isinstance(layouts, RetinaLayout):
        onvs, layouts = [onvs], [layouts]
    if len(onvs) != len(layouts) or not layouts:
        raise BiolabError(f"white_point needs one layout per ONV; got {len(onvs)} ONVs and "
                          f"{len(layouts)} layouts")
    percentile = check_range("white_point", "percentile", percentile, 1e-6, 100.0)
    _check_normalize(normalize)
    checked = [check_onv(o, lay) for o, lay in zip(onvs, layouts)]
    kinds = {kind for _, kind in checked}
    if len(kinds) > 1:
        raise BiolabError("cannot share a white point between RGB and spectral ONVs; draw them separately")
    values = np.concatenate([v for v, _ in checked])
    if kinds == {"rgb"} or normalize == "global":
        return _percentile_white(values, percentile)
    classes = np.concatenate([_classes(lay) for lay in layouts])
    return np.array([_percentile_white(values[classes == c], percentile) for c in range(len(CLASSES))])


def _check_normalize(normalize: str) -> None:
    if normalize not in NORMALIZE:
        raise BiolabError(f"normalize={normalize!r} is not a normalisation; allowed: {', '.join(NORMALIZE)}")


def _classes(layout: RetinaLayout) -> np.ndarray:
    return np.full(layout.n, _ROD) if layout.classes is None else layout.classes.astype(np.intp)


def _check_white(white, kind: str) -> float | np.ndarray:
    w = np.asarray(white, dtype=np.float64)
    allowed = "a positive number" + (" or 4 per-class values (L, M, S, rod)" if kind == "spectral" else "")
    if w.shape not in ((), (len(CLASSES),)) or (w.shape and kind == "rgb") \
            or not np.all(np.isfinite(w)) or not np.all(w > 0):
        raise BiolabError(f"white={white!r} is not a white point; allowed: {allowed}")
    return w


def onv_colors(onv, layout: RetinaLayout, *, white: float | Sequence[float] | None = None,
               exposure: float = 1.0, percentile: float = 99.0, normalize: str = "class") -> np.ndarray:
    """Display colours of an ONV's photoreceptors, tone-mapped (see the module docstring).

    Parameters
    ----------
    onv:
        ``3 * N`` RGB values (channel-major) or ``N`` spectral values.
    layout:
        The retina of the ONV.
    white:
        White point; ``None`` chooses it with :func:`white_point`. A spectral ONV also accepts
        4 per-class white points (L, M, S, rod).
    exposure:
        Multiplier after the white point, > 0.
    percentile:
        Percentile of the positive values used as the automatic white point.
    normalize:
        ``"class"`` or ``"global"`` white points for a spectral ONV (see :func:`white_point`).

    Returns
    -------
    np.ndarray
        (N, 3) sRGB colours in [0, 1].
    """
    values, kind = check_onv(onv, layout)
    _check_normalize(normalize)
    exposure = check_range("tone map", "exposure", exposure, 1e-9, None)
    if white is None:
        white = white_point(values, layout, percentile=percentile, normalize=normalize)
    white = _check_white(white, kind)
    if kind == "rgb":
        return tone_map(values.reshape(3, layout.n).T, white, exposure)
    classes = _classes(layout)
    level = tone_map(values, white[classes] if white.shape else white, exposure)
    return level[:, None] * CLASS_TINTS[classes]
