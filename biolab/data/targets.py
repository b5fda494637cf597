"""Where the foveation target is, how big, and where each eye looks: the randomisation, in one place.

Geometry (head frame, metres, :mod:`biolab.eye` conventions)
-----------------------------------------------------------
The head sits at the origin looking along +z; the eyes are ``biolab.Binocular()``'s, at
±31.5 mm on x (left at +x). For every pair:

1. The sphere's radius ``r`` is uniform in ``radius_m`` and its centre ``t`` lies at distance
   ``d`` (uniform in ``distance_m``) from the head centre, along the head-frame direction of
   angles θ_t uniform in ``azimuth_deg`` and φ_t uniform in ``elevation_deg``.
2. Each eye's initial gaze is drawn *around the target*, independently per eye: the gaze makes
   the angle ψ (the target's initial eccentricity) with the line from that eye to the sphere's
   centre, in a uniformly random direction about it. ψ = ``ecc_max_deg`` · u^``ecc_power``
   (u uniform in [0, 1)): with the defaults (80°, power 3) 40% of the targets lie within
   5° of the line of sight and 23% within 1° (where the last, corrective saccades need their
   precision) and the field is covered out to 80° (the 167.5° retina's edge is 83.75°), 37% of
   them beyond 20°.
   Gazes whose |φ| would exceed ``max_gaze_phi_deg`` (30°, about the eye's elevation range)
   get a new direction about the target, ψ kept. Why the limit: the label (Δθ, Δφ) of a target
   at a given place *on the retina* depends on the current φ (Δθ ≈ x / cos φ for a small
   eye-frame offset x), which the ONV does not show; with |φ| ≤ 30° (and target elevations
   within ±20°) that unpredictable part of the label's variance is 9 deg² (mean of Δθ and
   Δφ) against 32 deg² with 60° / ±30° (nearest-neighbour estimate on 40k pairs); near the fovea
   it is a few hundredths of a degree either way.
3. The label of an eye is (Δθ, Δφ) = (θ*, φ*) − (θ, φ), degrees: the target's gaze angles
   (:func:`biolab.eye.gaze_angles` of the centre seen from that eye) minus the current ones,
   Δθ wrapped into (−180°, 180°]. Rotating the eye by the label foveates the centre exactly.

4. The sphere's colour, one per render call, is drawn from ``colors``. The training default is
   :data:`MUTED_COLORS`: 64 greys and pale tints (brightness 0.15–1, every channel 0.6–1 of the
   brightest, so saturation ≤ 0.4), so that a network learns the sphere's outline rather than
   one white; the evaluation's saturated red, green, blue and yellow (saturation ≥ 0.78,
   :data:`EVAL_RANGES`) lie outside that range.

Random gazes rather than a fixed primary gaze make the label differ from the target's own
angles, so a network cannot learn "where is the sphere in the head" instead of "where is it
on the retina".
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

import numpy as np

from ..errors import BiolabError, check_range
from ..eye import INTERPUPILLARY_M

#: Eye centres in the head frame (left, right), metres: ``biolab.Binocular()``'s.
EYE_POSITIONS = np.array([[INTERPUPILLARY_M / 2, 0.0, 0.0], [-INTERPUPILLARY_M / 2, 0.0, 0.0]])


def muted_palette(n: int = 64, seed: int = 0) -> tuple[tuple[float, float, float], ...]:
    """``n`` reproducible greys and pale tints: brightness U(0.15, 1), each channel U(0.6, 1) of it."""
    rng = np.random.default_rng([seed, 0xC010])
    rgb = rng.uniform(0.15, 1.0, size=(n, 1)) * rng.uniform(0.6, 1.0, size=(n, 3))
    return tuple(tuple(round(float(c), 4) for c in row) for row in rgb)


#: The training set's sphere colours (module docstring, item 4).
MUTED_COLORS = muted_palette()


@dataclass(frozen=True)
class TargetRanges:
    """The randomisation of the foveation targets (defaults: the training set's).

    Attributes
    ----------
    radius_m:
        Sphere radius range (uniform), metres.
    distance_m:
        Range of the distance from the head centre to the sphere's centre (uniform), metres.
    azimuth_deg, elevation_deg:
        Ranges of the head-frame angles θ_t, φ_t of the sphere's centre (uniform), degrees.
    ecc_max_deg, ecc_power:
        Initial eccentricity ψ = ecc_max_deg · u^ecc_power, u uniform in [0, 1).
    max_gaze_phi_deg:
        Largest |φ| of an initial gaze.
    colors:
        RGB reflectances of the sphere, one drawn per render batch (training: :data:`MUTED_COLORS`).
    """

    radius_m: tuple[float, float] = (0.05, 0.10)
    distance_m: tuple[float, float] = (0.5, 1.0)
    azimuth_deg: tuple[float, float] = (-40.0, 40.0)
    elevation_deg: tuple[float, float] = (-20.0, 20.0)
    ecc_max_deg: float = 80.0
    ecc_power: float = 3.0
    max_gaze_phi_deg: float = 30.0
    colors: tuple[tuple[float, float, float], ...] = MUTED_COLORS

    def __post_init__(self):
        for name in ("radius_m", "distance_m", "azimuth_deg", "elevation_deg"):
            lo, hi = (float(v) for v in getattr(self, name))
            if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
                raise BiolabError(f"target ranges: {name}={getattr(self, name)!r} must be two finite "
                                  f"numbers lo <= hi")
            object.__setattr__(self, name, (lo, hi))
        if self.radius_m[0] <= 0 or self.distance_m[0] <= self.radius_m[1] + INTERPUPILLARY_M:
            raise BiolabError("target ranges: radii must be positive and every sphere must lie in front "
                              f"of the eyes (distance_m[0] > radius_m[1] + {INTERPUPILLARY_M} m)")
        check_range("target ranges", "ecc_max_deg", self.ecc_max_deg, 0, 90)
        check_range("target ranges", "ecc_power", self.ecc_power, 0.1, 10)
        check_range("target ranges", "max_gaze_phi_deg", self.max_gaze_phi_deg, 10, 85)
        colors = tuple(tuple(float(c) for c in rgb) for rgb in self.colors)
        if not colors or any(len(c) != 3 or not all(0 <= v <= 1 for v in c) for c in colors):
            raise BiolabError(f"target ranges: colors={self.colors!r} must be RGB triples in [0, 1]")
        object.__setattr__(self, "colors", colors)

    def to_dict(self) -> dict:
        """JSON-ready form (lists), as stored in the dataset's attrs."""
        return {k: (list(map(list, v)) if k == "colors" else list(v) if isinstance(v, tuple) else v)
                for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict) -> "TargetRanges":
        """Inverse of :meth:`to_dict`."""
        known = {f.name for f in fields(cls)}
        return cls(**{k: tuple(map(tuple, v)) if k == "colors" else tuple(v) if isinstance(v, list) else v
                      for k, v in d.items() if k in known})


#: Evaluation targets: sizes just outside the training range on both sides, saturated spheres
#: (training saw greys and pale tints) and the full training field of distances and angles.
EVAL_RANGES = TargetRanges(radius_m=(0.035, 0.12), distance_m=(0.5, 1.0),
                           colors=((0.8, 0.1, 0.1), (0.1, 0.7, 0.1), (0.2, 0.3, 0.9), (0.9, 0.8, 0.1)))
#: Initial eccentricity of evaluation (and task) targets: uniform over the field, where the
#: training set's power 3 crowds the fovea.
EVAL_ECC_POWER = 1.0
#: Radii the evaluation refuses (inside the training range): targets are redrawn there.
EVAL_EXCLUDE_RADIUS_M = TargetRanges().radius_m


def unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def direction(theta_deg, phi_deg) -> np.ndarray:
    """Vectorised :func:`biolab.eye.gaze_direction`: (..., 3) unit vectors."""
    t, p = np.radians(theta_deg), np.radians(phi_deg)
    return np.stack([np.sin(t) * np.cos(p), np.sin(p), np.cos(t) * np.cos(p)], axis=-1)


def angles(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vectorised :func:`biolab.eye.gaze_angles`: (θ, φ) degrees of (..., 3) directions."""
    v = unit(v)
    return np.degrees(np.arctan2(v[..., 0], v[..., 2])), np.degrees(np.arcsin(np.clip(v[..., 1], -1, 1)))


def wrap_deg(a: np.ndarray) -> np.ndarray:
    """Angles into (−180°, 180°]."""
    return 180.0 - np.mod(180.0 - a, 360.0)


def labels(targets: np.ndarray, gazes: np.ndarray) -> np.ndarray:
    """(n, 2, 2) per-eye (Δθ, Δφ) degrees from gazes (n, 2, 2) (θ, φ) to targets (n, 3), head frame."""
    th, ph = angles(targets[:, None, :] - EYE_POSITIONS[None])
    return np.stack([wrap_deg(th - gazes[..., 0]), ph - gazes[..., 1]], axis=-1)


def angular_error_deg(targets: np.ndarray, gazes: np.ndarray) -> np.ndarray:
    """(n, 2) angle between each eye's gaze and the line from that eye to the target centre."""
    to_target = unit(targets[:, None, :] - EYE_POSITIONS[None])
    g = direction(gazes[..., 0], gazes[..., 1])
    # atan2 of |cross| and dot stays exact near 0°, where arccos loses half its digits
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(to_target, g), axis=-1), (to_target * g).sum(-1)))


def _perpendicular_basis(w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    helper = np.where(np.abs(w[..., 1:2]) < 0.9, [0.0, 1.0, 0.0], [1.0, 0.0, 0.0])
    a = unit(np.cross(w, helper))
    return a, np.cross(w, a)


def sample_targets(rng: np.random.Generator, n: int, ranges: TargetRanges = TargetRanges(),
                   exclude_radius: tuple[float, float] | None = None, share: int = 1) -> dict[str, np.ndarray]:
    """Draw ``n`` targets and both eyes' initial gazes (see the module docstring).

    Parameters
    ----------
    rng:
        The generator (a chunk's, so the chunk depends only on its seed).
    n:
        Number of pairs.
    ranges:
        The randomisation.
    exclude_radius:
        Radii in this open interval are redrawn (evaluation: sizes never seen in training).
    share:
        Consecutive pairs that share one target (and radius): a scene that cannot move its
        target within a render call (the body scene) draws one per call; the gazes stay
        independent.

    Returns
    -------
    dict
        ``target`` (n, 3) head-frame centres (m), ``radius`` (n,) m, ``gaze`` (n, 2, 2) initial
        (θ, φ) per eye (deg), ``label`` (n, 2, 2) (Δθ, Δφ) per eye (deg), ``eccentricity``
        (n, 2) ψ per eye (deg).
    """
    share = check_range("targets", "share", share, 1, max(1, n), integer=True)
    if n % share:
        raise BiolabError(f"targets: n={n} pairs must be a multiple of share={share}")
    targets = n // share
    radius = rng.uniform(*ranges.radius_m, size=targets)
    if exclude_radius is not None:
        lo, hi = exclude_radius
        outside = [r for r in ((ranges.radius_m[0], lo), (hi, ranges.radius_m[1])) if r[1] > r[0]]
        if not outside:
            raise BiolabError(f"the radius range {ranges.radius_m} lies inside the excluded {exclude_radius}")
        widths = np.array([b - a for a, b in outside])
        pick = rng.choice(len(outside), size=targets, p=widths / widths.sum())
        u = rng.uniform(size=targets)
        radius = np.array([outside[k][0] + ui * (outside[k][1] - outside[k][0]) for k, ui in zip(pick, u)])
    dist = rng.uniform(*ranges.distance_m, size=targets)
    target = dist[:, None] * direction(rng.uniform(*ranges.azimuth_deg, size=targets),
                                       rng.uniform(*ranges.elevation_deg, size=targets))
    radius, target = np.repeat(radius, share), np.repeat(target, share, axis=0)
    w = unit(target[:, None, :] - EYE_POSITIONS[None])           # (n, 2, 3) eye → target
    a, b = _perpendicular_basis(w)
    gaze = np.empty((n, 2, 2))
    ecc = np.empty((n, 2))
    todo = np.ones((n, 2), dtype=bool)
    for _ in range(1000):  # redraw the few gazes beyond max_gaze_phi_deg; bounded, deterministic
        k = int(todo.sum())
        if k == 0:
            break
        if k == todo.size:
            ecc[:] = ranges.ecc_max_deg * rng.uniform(size=(n, 2)) ** ranges.ecc_power
        # only the direction is redrawn, so the eccentricity keeps its distribution
        alpha = rng.uniform(0, 2 * np.pi, size=k)
        p, al = np.radians(ecc[todo])[:, None], alpha[:, None]
        g = np.cos(p) * w[todo] + np.sin(p) * (np.cos(al) * a[todo] + np.sin(al) * b[todo])
        th, ph = angles(g)
        gaze[todo] = np.stack([th, ph], axis=-1)
        todo[todo] = np.abs(ph) > ranges.max_gaze_phi_deg
    else:  # pragma: no cover - only with a target range beyond the gaze limit
        raise BiolabError(f"cannot draw gazes within |phi| <= {ranges.max_gaze_phi_deg} deg for these "
                          "target elevations; lower elevation_deg or raise max_gaze_phi_deg")
    return {"target": target, "radius": radius, "gaze": gaze, "label": labels(target, gaze),
            "eccentricity": ecc}
