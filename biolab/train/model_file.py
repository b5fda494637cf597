"""Trained model files: ``save_model`` / ``load_model`` (the contract read by evaluation and control).

A model file is one ``torch.save`` dict, loadable with ``weights_only=True`` (no pickled code):
``format`` (``"biolab.model/1"``), ``net`` (the :class:`~biolab.nets.VisionDNN` configuration),
``state`` (weights and the scaling buffers), ``scaling`` (the :class:`~biolab.nets.ScaledNet`'s
input front and label knee; absent in files written before they existed, which read as the raw
ONV and no knee) and ``meta`` (JSON text: training configuration, dataset attrs, results).
Files are written atomically (a temporary file renamed into place), so a killed run never leaves
a half-written model.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import torch

from ..errors import BiolabError
from ..nets import ScaledNet, VisionDNN

MODEL_FORMAT = "biolab.model/1"


def atomic_save(obj, path) -> Path:
    """``torch.save`` to ``path`` through a temporary file in the same folder, then rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as f:
        torch.save(obj, f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    return path


def save_model(path, model: ScaledNet, meta: dict | None = None) -> Path:
    """Write a trained model (network, scaling buffers and ``meta``) to ``path``.

    Parameters
    ----------
    path
        Destination file (conventionally ``*.pt``).
    model
        A :class:`~biolab.nets.ScaledNet` around a :class:`~biolab.nets.VisionDNN`.
    meta
        JSON-serialisable information kept with the model (training configuration, dataset attrs).

    Returns
    -------
    Path
        ``path``.
    """
    if not isinstance(model, ScaledNet) or not isinstance(model.net, VisionDNN):
        raise BiolabError("save_model needs a ScaledNet around a VisionDNN (as fit() trains)")
    state = {k: v.detach().cpu() for k, v in model.state_dict().items()}
    return atomic_save({"format": MODEL_FORMAT, "net": dict(model.net.config), "state": state,
                        "scaling": model.scaling, "meta": json.dumps(meta or {}, default=str)}, path)


def trained_for(model) -> tuple[str | None, str | None]:
    """What ``model`` was trained for: its part (``left``/``right`` for a vision DNN's eye,
    ``voluntary``, ``reflex`` or ``coordination`` for a motor DNN) and the complex of its dataset
    (None for foveation); ``(None, None)`` for anything that is not a loaded model."""
    meta = getattr(model, "meta", None) or {}
    return meta.get("eye"), meta.get("dataset_attrs", {}).get("complex")


def trained_retina(model) -> dict:
    """The retina a vision model's data were rendered with, as ``Eye`` keywords (``layout``,
    ``layout_params``, ``seed``: ``body.eyes(**trained_retina(model))``), read from either
    dataset kind's attrs (foveation: ``layout``, ``layout_params``, ``seeds``; limb vision:
    ``layout`` ``{"name", "params", "seed"}``); {} for anything else."""
    attrs = (getattr(model, "meta", None) or {}).get("dataset_attrs", {})
    layout = attrs.get("layout")
    if isinstance(layout, dict):
        return {"layout": layout.get("name"), "layout_params": dict(layout.get("params") or {}), "seed": layout.get("seed")}
    if layout is None:
        return {}
    return {"layout": layout, "layout_params": dict(attrs.get("layout_params") or {}),
            "seed": attrs.get("seeds", {}).get("retina")}


def load_model(path, device: str | torch.device = "cpu") -> ScaledNet:
    """Load a model file written by :func:`save_model`, ready for inference (``eval()`` mode).

    The module maps raw ONVs ``(B, F)`` float32, exactly as rendered, to outputs ``(B, 2)`` in
    degrees for foveation (Δθ, Δφ); ``model.meta`` holds the training configuration and the
    dataset's attrs.
    """
    path = Path(path)
    if not path.is_file():
        raise BiolabError(f"no model file at {path}; train one with `biolab train foveation DATA -o OUT`")
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:
        raise BiolabError(f"{path} is not a biolab model file ({type(e).__name__})") from None
    if not isinstance(blob, dict) or blob.get("format") != MODEL_FORMAT:
        raise BiolabError(f"{path} is not a {MODEL_FORMAT} file")
    cfg = dict(blob["net"])
    net = VisionDNN(cfg["in_features"], cfg["out_features"], hidden=cfg["hidden"],
                    activation=cfg["activation"], init=cfg["init"], seed=cfg["seed"])
    state = blob["state"]
    model = ScaledNet(net, state["in_mean"], state["in_scale"], state["out_mean"], state["out_scale"],
                      **blob.get("scaling", {}))
    model.load_state_dict(state)
    model.meta = json.loads(blob["meta"])
    return model.to(device).eval()
