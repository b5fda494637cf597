"""Training a complex's motor DNNs: the ``biolab.motor/2`` reader and :func:`fit_motor`.

A row of the store is a trial; it gives one training sample per control step. The chunk grid,
the seeded validation split (whole trials: validation reaches are never trained on) and the
streaming of :class:`~biolab.train.dataset.ChunkStream` are the vision datasets'.

The label is the teacher's desired activation (``desired``: its static optimisation without the
one-step bounds of activation dynamics; :mod:`biolab.control.features` says why). The voluntary
DNN's input is the stored voluntary state without its last M values, the current activations.

- ``part="voluntary"``: voluntary inputs → desired activations, every step of the trial.
- ``part="reflex"``: reflex inputs → desired activations during the hold (steps from
  ``hold_step`` on). With a ``base_model`` (the trained voluntary DNN) the label is the teacher's activation
  minus the voluntary DNN's prediction: the reflex learns what the voluntary DNN leaves undone,
  so their sum, which the controller applies, imitates the teacher without counting a
  correction twice.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import BiolabError
from ..nets.motor import REFLEX_HIDDEN, VOLUNTARY_HIDDEN
from .dataset import ChunkedData

FORMAT = "biolab.motor/2"
PARTS = ("voluntary", "reflex")


class MotorData(ChunkedData):
    """An opened motor dataset, read by chunk for one of its two networks.

    Parameters
    ----------
    path
        The dataset directory (``biolab synth motor``).
    part
        ``"voluntary"`` or ``"reflex"``.
    base_model
        For the reflex: a voluntary model (loaded, or a model file) whose predictions are
        subtracted from the labels (module docstring).
    """

    units = "activation"

    def __init__(self, path, part: str = "voluntary", base_model=None):
        import zarr

        self.path = Path(path)
        if part not in PARTS:
            raise BiolabError(f"motor network {part!r} is not one of {', '.join(PARTS)}")
        try:
            group = zarr.open_group(str(self.path), mode="r")
            attrs = dict(group.attrs)
        except Exception as e:
            raise BiolabError(f"{self.path} is not a zarr dataset ({type(e).__name__}); make one with "
                              "`biolab synth motor --complex left_arm --n N -o DIR`") from None
        if attrs.get("format") != FORMAT:
            raise BiolabError(f"{self.path} has format {attrs.get('format')!r}, expected {FORMAT!r}")
        self.attrs, self.eye, self.part = attrs, part, part
        self.group = group
        f = attrs["features"]
        self.n, self.chunk = int(attrs["n"]), int(attrs["chunk"])
        if self.n < 2:
            raise BiolabError(f"{self.path}: {self.n} complete trials; training needs at least two")
        self.first_step = 0 if part == "voluntary" else int(f["hold_step"])
        self.samples_per_row = int(f["steps"]) - self.first_step
        self.num_outputs = int(f["muscles"])
        self.num_features = int(f[part]) - (self.num_outputs if part == "voluntary" else 0)
        self.outputs = tuple(f"a_{m}" for m in attrs.get("muscles", range(self.num_outputs)))
        self.default_hidden = VOLUNTARY_HIDDEN if part == "voluntary" else REFLEX_HIDDEN
        if base_model is not None and part != "reflex":
            raise BiolabError("a base model only applies to the reflex network (it learns the voluntary's residual)")
        if isinstance(base_model, (str, Path)):
            from .model_file import load_model

            base_model = load_model(base_model)
        self.base_model = base_model

    @property
    def title(self) -> str:
        return f"{self.attrs['complex']} {self.part}"

    def read_chunk(self, i: int, rows: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Inputs ``(m·S, F)`` and labels ``(m·S, M)`` float32 of chunk ``i``'s trials ``rows``."""
        start, stop = self.bounds(i)
        pick = slice(None) if rows is None else rows
        steps = slice(self.first_step, None)
        v = np.asarray(self.group["voluntary"][start:stop])[pick][:, steps]
        v = v.reshape(-1, v.shape[-1])
        y = np.asarray(self.group["desired"][start:stop])[pick][:, steps]
        y = y.reshape(-1, y.shape[-1]).copy()
        v = np.ascontiguousarray(v[:, :-self.num_outputs])
        if self.part == "voluntary":
            return v, y
        x = np.asarray(self.group["reflex"][start:stop])[pick][:, steps]
        if self.base_model is not None:
            import torch

            with torch.no_grad():
                y -= self.base_model(torch.from_numpy(v)).numpy()
        return x.reshape(-1, x.shape[-1]), y

    def __repr__(self) -> str:
        return (f"MotorData({str(self.path)!r}, {self.part}: {self.n:,} trials of {self.samples_per_row} "
                f"samples, {self.num_features} inputs → {self.num_outputs})")


def open_training_data(path, part: str, base_model=None) -> ChunkedData:
    """The dataset at ``path`` for network ``part``, whatever its kind (foveation, limb vision or motor).

    ``part`` is the eye (``left``/``right``) of a foveation or limb vision dataset, the network
    (``voluntary``/``reflex``) of a motor dataset.
    """
    from .dataset import FORMAT as FOVEATION_FORMAT
    from .dataset import FoveationData
    from .limb import FORMAT as LIMB_FORMAT
    from .limb import LimbData

    fmt = None
    try:
        import zarr

        fmt = zarr.open_group(str(path), mode="r").attrs.get("format")
    except Exception:  # FoveationData gives the one-line error for a missing or foreign folder
        pass
    if fmt == FORMAT:
        return MotorData(path, part, base_model)
    if base_model is not None:
        raise BiolabError(f"{path} is a {fmt or FOVEATION_FORMAT} dataset; a base model applies to motor reflex networks only")
    if fmt == LIMB_FORMAT:
        return LimbData(path, eye=part)
    return FoveationData(path, eye=part)


def fit_motor(dataset_dir, out_dir, reflex: bool = True, **kwargs) -> dict[str, Path]:
    """Train a complex's voluntary DNN, then its reflex DNN on the voluntary's residual.

    Parameters
    ----------
    dataset_dir
        A ``biolab.motor/2`` dataset (``biolab synth motor``).
    out_dir
        The run folder: ``voluntary/`` and ``reflex/``, each a :func:`~biolab.train.fit` run
        (checkpoint, best ``model.pt``, log, plot); rerun to resume.
    reflex
        Also train the reflex DNN.
    **kwargs
        :func:`~biolab.train.fit` options (``epochs``, ``batch``, ``lr``, ``net``, …), for both.

    Returns
    -------
    dict
        ``{"voluntary": path, "reflex": path}`` of the best model files.
    """
    from .trainer import fit

    out = Path(out_dir)
    if open_training_data(dataset_dir, "voluntary").__class__ is not MotorData:
        raise BiolabError(f"{dataset_dir} is not a {FORMAT} dataset; make one with `biolab synth motor`")
    paths = {"voluntary": fit(dataset_dir, out / "voluntary", eye="voluntary", **kwargs)}
    if reflex:
        paths["reflex"] = fit(dataset_dir, out / "reflex", eye="reflex", base_model=paths["voluntary"], **kwargs)
    return paths
