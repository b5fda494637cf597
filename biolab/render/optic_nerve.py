"""ONVs and the rays behind them: the result of rendering a batch of retinas.

ONV formats (the public contract)
---------------------------------
RGB variants
    each view's ONV holds 3·N linear radiances, channel-major ``[R1…RN, G1…GN, B1…BN]``
    (10,800 values for the paper's 3,600 photoreceptors); ``onv.reshape(3, N).T`` gives the
    (N, 3) colours in layout order.
Spectral variants
    each view's ONV holds N values: photoreceptor i reports its own class's excitation
    ``∫ s_c(λ) L(λ) dλ`` (nm · W m⁻² sr⁻¹ nm⁻¹), with ``s_c`` the peak-normalised Stockman–Sharpe
    2° fundamental of its class (L, M, S) or the CIE 1951 scotopic curve (rod); ``classes``
    (N,) gives each photoreceptor's class code (:data:`biolab.CLASSES`).

Values are radiance along each photoreceptor's chief-ray bundle (pinhole: its single ray). For
a fixed pupil the irradiance on the photoreceptor is this radiance times a constant solid angle;
the lab reports radiance so a constant environment of radiance L reads L everywhere.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import BiolabError
from ..retina import RetinaLayout


@dataclass
class OpticNerve:
    """ONVs of B views with the geometry of their photoreceptor rays.

    Attributes
    ----------
    onv:
        (B, 3N) float32 in RGB variants, (B, N) in spectral ones (see the module docstring).
    retinas:
        (B,) the layout each view used.
    origins, directions:
        (B, N, 3) world-space chief rays of the photoreceptors (metres, unit vectors).
    to_world:
        (B, 4, 4) eye-to-world poses.
    eyes:
        (B,) ``"left"``/``"right"``.
    mode:
        ``"rgb"`` or ``"spectral"``.
    meta:
        Variant, spp, seed and optics of the render.
    """

    onv: np.ndarray
    retinas: list[RetinaLayout]
    origins: np.ndarray
    directions: np.ndarray
    to_world: np.ndarray
    eyes: list[str]
    mode: str = "rgb"
    meta: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.onv)

    @property
    def n(self) -> int:
        """Photoreceptors per view."""
        return self.retinas[0].n

    def colors(self, view: int = 0) -> np.ndarray:
        """(N, 3) RGB of view ``view`` (RGB mode) or (N,) excitations (spectral mode)."""
        return self.onv[view].reshape(3, -1).T if self.mode == "rgb" else self.onv[view]

    def classes(self, view: int = 0) -> np.ndarray | None:
        """(N,) class codes of view ``view``'s photoreceptors (spectral mode)."""
        return self.retinas[view].classes

    def view(self, view: int) -> "OpticNerve":
        """A one-view OpticNerve of view ``view``."""
        s = slice(view, view + 1)
        return OpticNerve(self.onv[s], self.retinas[s], self.origins[s], self.directions[s],
                          self.to_world[s], self.eyes[s], self.mode, dict(self.meta))

    def save(self, path, view: int = 0) -> Path:
        """Write view ``view`` as the CLI's npz contract.

        Keys: ``onv``, ``origins`` (N,3), ``directions`` (N,3) world space, ``retina_xy`` (N,2)
        mm in the eye frame, ``to_world`` (4,4), ``layout`` (name), ``eye``, ``mode``,
        ``classes`` (N,) in spectral mode, and ``variant``, ``spp``, ``seed``.
        """
        if not 0 <= view < len(self):
            raise BiolabError(f"view {view} out of range: this result has {len(self)} views")
        retina = self.retinas[view]
        extra = {} if retina.classes is None else {"classes": retina.classes}
        path = Path(path)
        if path.suffix != ".npz":  # numpy appends it; return the name of the file written
            path = path.with_name(path.name + ".npz")
        np.savez_compressed(path, onv=self.onv[view], origins=self.origins[view],
                            directions=self.directions[view], retina_xy=retina.xy,
                            to_world=self.to_world[view], layout=retina.name, eye=self.eyes[view],
                            mode=self.mode, **extra, **{k: v for k, v in self.meta.items() if v is not None})
        return path

    def figure(self):
        """A matplotlib figure of every view's response map (the paper's Figs. 6-7)."""
        from ..viz import plot_binocular, plot_response

        if len(self) == 2:
            return plot_binocular(self.onv[0], self.retinas[0], self.onv[1], self.retinas[1])
        return plot_response(self.onv[0], self.retinas[0])

    def _repr_png_(self) -> bytes:
        from ..viz import figure_png

        return figure_png(self.figure())

    def __repr__(self) -> str:
        return (f"OpticNerve({len(self)} views × {self.n} photoreceptors, {self.mode}, "
                f"eyes={self.eyes}, onv shape {self.onv.shape})")
