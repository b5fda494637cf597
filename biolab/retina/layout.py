"""The photoreceptor layout of one retina: a class that owns its positions and classes.

Coordinates
-----------
A layout places photoreceptors on the spherical retina of an eye of radius ``radius_mm``. It
stores them as ``xy`` (N, 2) in millimetres on the *flattened* retina: the azimuthal-equidistant
map around the fovea, so ``|xy|`` is the arc length along the retina from the foveal centre and
``atan2(y, x)`` the polar angle. The retinal eccentricity is ``psi = |xy| / radius_mm`` (radians,
the angle at the eye's centre between the photoreceptor and the posterior pole).

In the eye frame (the Mitsuba camera convention: +z is the gaze, +y up, +x the eye's left) the
photoreceptor sits at ``R (sin psi cos a, sin psi sin a, -cos psi)``. With the default pinhole at
the eye's centre the photoreceptor at eccentricity ``psi`` sees the world at visual eccentricity
``psi`` on the opposite side: the image is inverted, as in the paper's Fig. 6.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import BiolabError

#: Photoreceptor classes, indexed by the integer codes in :attr:`RetinaLayout.classes`.
CLASSES = ("L", "M", "S", "rod")


@dataclass(frozen=True, eq=False)
class RetinaLayout:
    """Photoreceptor positions (and optionally classes) of one retina.

    Parameters
    ----------
    name:
        Name of the layout plugin that made it.
    xy:
        (N, 2) positions in mm on the flattened retina (see the module docstring).
    radius_mm:
        Radius of the eye's sphere.
    classes:
        Optional (N,) integer codes into :data:`CLASSES`; ``None`` until a spectral sensor or
        :func:`biolab.retina.assign_classes` gives them.
    rings:
        Optional (N,) ring index for layouts that have rings (log-polar), else ``None``.
    params:
        The parameters the layout was made with (for metadata and reproducibility).
    """

    name: str
    xy: np.ndarray
    radius_mm: float = 12.0
    classes: np.ndarray | None = None
    rings: np.ndarray | None = None
    params: dict = field(default_factory=dict)

    def __post_init__(self):
        xy = np.ascontiguousarray(self.xy, dtype=np.float64)
        if xy.ndim != 2 or xy.shape[1] != 2 or len(xy) == 0:
            raise BiolabError(f"layout {self.name!r} gave positions of shape {xy.shape}; "
                              f"a layout must give an (N, 2) array of retina x, y in mm, N >= 1")
        if not np.isfinite(xy).all():
            raise BiolabError(f"layout {self.name!r} gave non-finite positions")
        psi_max = float(np.max(np.hypot(xy[:, 0], xy[:, 1]))) / self.radius_mm
        if psi_max >= np.pi:
            raise BiolabError(
                f"layout {self.name!r} places photoreceptors {np.degrees(psi_max):.1f} deg from the "
                f"fovea; positions must lie within 180 deg (|xy| < pi * radius_mm)")
        xy.setflags(write=False)
        object.__setattr__(self, "xy", xy)
        for attr, dtype, hi in (("classes", np.int8, len(CLASSES) - 1), ("rings", np.int16, 32767)):
            value = getattr(self, attr)
            if value is None:
                continue
            raw = np.asarray(value)
            if raw.shape != (len(xy),):
                raise BiolabError(f"layout {self.name!r}: {attr} has shape {raw.shape}, "
                                  f"expected ({len(xy)},)")
            # Checked before the cast to a small integer type, which would wrap 257 to 1 and
            # truncate 1.5 to 1 without a word.
            try:
                valid = bool(np.all((raw == np.round(raw)) & (raw >= 0) & (raw <= hi)))
            except TypeError:
                valid = False
            if not valid:
                what = f"class codes must be integers in 0..{hi} ({', '.join(CLASSES)})" \
                    if attr == "classes" else f"ring indices must be integers in 0..{hi}"
                raise BiolabError(f"layout {self.name!r}: {what}")
            value = raw.astype(dtype)
            value.setflags(write=False)
            object.__setattr__(self, attr, value)

    @property
    def n(self) -> int:
        """Number of photoreceptors."""
        return len(self.xy)

    def __len__(self) -> int:
        return self.n

    @property
    def eccentricity(self) -> np.ndarray:
        """(N,) retinal eccentricity in radians."""
        return np.hypot(self.xy[:, 0], self.xy[:, 1]) / self.radius_mm

    @property
    def eccentricity_deg(self) -> np.ndarray:
        """(N,) retinal eccentricity in degrees."""
        return np.degrees(self.eccentricity)

    @property
    def polar_angle(self) -> np.ndarray:
        """(N,) polar angle on the retina in radians, in (-pi, pi]."""
        return np.arctan2(self.xy[:, 1], self.xy[:, 0])

    @property
    def field_of_view_deg(self) -> float:
        """Full angular extent of the layout (twice its largest eccentricity), degrees."""
        return 2.0 * float(self.eccentricity_deg.max())

    def points(self) -> np.ndarray:
        """(N, 3) photoreceptor positions on the retinal sphere, eye frame, mm."""
        psi, a = self.eccentricity, self.polar_angle
        s = np.sin(psi)
        return self.radius_mm * np.stack([s * np.cos(a), s * np.sin(a), -np.cos(psi)], axis=1)

    def with_classes(self, classes: np.ndarray) -> "RetinaLayout":
        """A copy of this layout with the given photoreceptor classes."""
        return RetinaLayout(self.name, self.xy, self.radius_mm, classes, self.rings, dict(self.params))

    def class_names(self) -> np.ndarray | None:
        """(N,) class names (``'L'``, ``'M'``, …) or ``None`` when the layout has no classes."""
        return None if self.classes is None else np.asarray(CLASSES)[self.classes]

    def save(self, path) -> None:
        """Write positions (and classes) as ``.npy`` (N×2 or N×3) or ``.csv`` (x_mm,y_mm[,class]).

        The written file loads back with the ``file`` layout.
        """
        from .builtin.from_file import write_positions

        write_positions(path, self)

    def __repr__(self) -> str:
        ecc = self.eccentricity_deg
        cls = "" if self.classes is None else ", " + ":".join(
            f"{c}={int((self.classes == i).sum())}" for i, c in enumerate(CLASSES) if (self.classes == i).any())
        return (f"RetinaLayout({self.name!r}, n={self.n}, eccentricity {ecc.min():.2f}-{ecc.max():.2f} deg, "
                f"radius {self.radius_mm:g} mm{cls})")

    def _repr_png_(self) -> bytes:
        from ..viz import figure_png, plot_layout

        return figure_png(plot_layout(self))
