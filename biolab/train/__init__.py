"""Training the vision (foveation, limb vision) and motor DNNs: streamed zarr datasets, Adam + MSE, early stopping, resumable, DDP.

>>> from biolab.train import fit, load_model
>>> path = fit("data/foveation", "runs/left", eye="left")        # doctest: +SKIP
>>> model = load_model(path)                                      # raw ONVs (B, F) → (B, 2) degrees

Modules: :mod:`~biolab.train.dataset` (the zarr contract, chunked reader, split),
:mod:`~biolab.train.trainer` (``fit``), :mod:`~biolab.train.model_file` (``save_model``,
``load_model``), :mod:`~biolab.train.checkpoint`, :mod:`~biolab.train.history` (CSV, Fig. 9 plots),
:mod:`~biolab.train.distributed` (DDP), :mod:`~biolab.train.motor` (motor datasets, ``fit_motor``), :mod:`~biolab.train.limb` (limb vision datasets), :mod:`~biolab.train.config` (defaults and the reading of
the paper's Adam numbers), :mod:`~biolab.train.sweeps`, :mod:`~biolab.train.experiments` and
:mod:`~biolab.train.findings` (the paper's Section 7).
"""

from __future__ import annotations

from .config import DEFAULTS, RECIPES

# torch and zarr load on first use, so ``biolab --help`` and the other commands stay fast.
_LAZY = {
    "ChunkStream": "dataset", "FoveationData": "dataset", "fit": "trainer",
    "load_model": "model_file", "save_model": "model_file", "trained_for": "model_file", "trained_retina": "model_file", "plot_curves": "history",
    "plot_epoch_times": "history", "read_log": "history", "run_study": "experiments",
    "MotorData": "motor", "fit_motor": "motor", "LimbData": "limb",
}

__all__ = ["DEFAULTS", "RECIPES", *_LAZY]


def __getattr__(name):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module 'biolab.train' has no attribute {name!r}")
