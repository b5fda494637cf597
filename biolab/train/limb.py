"""Reading a limb vision dataset (``biolab.limb/1``, :mod:`biolab.data.limb`) for one eye's DNN.

A row is a sample: one eye's ONV ``(F,)`` and the label ``(Δx, Δy, Δz)`` = end effector minus
target, metres. The chunk grid, the seeded validation split and the streaming are the foveation
data's (:class:`~biolab.train.dataset.ChunkedData`); the ONVs share one input scale as the
foveation ONVs do (one physical quantity).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import BiolabError
from ..nets import PAPER_HIDDEN
from .dataset import EYES, ChunkedData

FORMAT = "biolab.limb/1"


class LimbData(ChunkedData):
    """An opened limb vision dataset: one eye's ONVs and the labels, read by chunk.

    Parameters
    ----------
    path
        The dataset directory (``biolab synth limb``).
    eye
        ``"left"`` or ``"right"``: whose ONVs.
    """

    units = "m"
    outputs = ("dx", "dy", "dz")
    num_outputs = 3
    default_hidden = PAPER_HIDDEN
    shared_input_scale = True

    def __init__(self, path, eye: str = "left"):
        import zarr

        self.path = Path(path)
        if eye not in EYES:
            raise BiolabError(f"eye {eye!r} is not one of {', '.join(EYES)}")
        try:
            group = zarr.open_group(str(self.path), mode="r")
            attrs = dict(group.attrs)
        except Exception as e:  # zarr's own errors are long and deep; say what the user can do
            raise BiolabError(f"{self.path} is not a zarr dataset ({type(e).__name__}); make one with "
                              "`biolab synth limb --complex left_arm --n N -o DIR`") from None
        if attrs.get("format") != FORMAT:
            raise BiolabError(f"{self.path} has format {attrs.get('format')!r}, expected {FORMAT!r}")
        self.attrs, self.eye, self.group = attrs, eye, group
        self.eye_index = list(attrs["eyes"]).index(eye)
        self.n, self.chunk = int(attrs["n"]), int(attrs["chunk"])
        self.num_features = int(attrs["features"]["onv"])
        if self.n < 2:
            raise BiolabError(f"{self.path}: {self.n} complete samples; training needs at least two")

    @property
    def title(self) -> str:
        return f"{self.attrs['complex']}, {self.eye} eye"

    def read_chunk(self, i: int, rows: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """ONVs ``(m, F)`` float32 and labels ``(m, 3)`` metres of chunk ``i`` (its ``rows``)."""
        start, stop = self.bounds(i)
        onv = np.asarray(self.group["onv"][start:stop, self.eye_index, :])
        label = np.asarray(self.group["label"][start:stop], dtype=np.float32)
        if rows is not None:
            onv, label = onv[rows], label[rows]
        return onv.astype(np.float32), label

    def __repr__(self) -> str:
        return (f"LimbData({str(self.path)!r}, {self.attrs['complex']}, eye={self.eye!r}: {self.n:,} samples, "
                f"{self.num_features} features, {self.num_chunks} chunks of {self.chunk})")
