"""``fit``: train a DNN on a foveation, limb vision or motor dataset, resumably, on any device, data-parallel.

The dataset says what is learnt (:func:`~biolab.train.motor.open_training_data`): a foveation
set gives one eye's ONVs → (Δθ, Δφ) degrees, a limb vision set one eye's ONVs → (Δx, Δy, Δz)
metres (:mod:`biolab.train.limb`), a motor set one complex's voluntary or reflex inputs
→ activations, or its coordination DNN's, trained on the static optimisation's objective
instead of an MSE (:mod:`biolab.train.motor`); the network is a
:class:`~biolab.nets.VisionDNN` of the sizes the data and ``net`` give, inside a
:class:`~biolab.nets.ScaledNet`.

What a run leaves in ``out_dir``:

- ``checkpoint.pt`` — the state after the last *complete* epoch (weights, Adam state, step-size
  schedule, history, early-stopping state); written atomically every epoch, so killing the run at
  any moment and calling ``fit`` again continues from there;
- ``model.pt`` — the best model so far (lowest validation MSE), a :func:`save_model` file;
- ``log.csv`` — one row per epoch (:data:`biolab.train.history.COLUMNS`);
- ``val_mse.png`` — validation MSE against epoch (the paper's Fig. 9 style), drawn when a run ends.

Early stopping: an epoch *improves* when its validation MSE is more than ``min_delta`` (relative,
0.1% by default) below the best so far; smaller gains are "negligible". Training stops after
``patience`` (10) successive epochs without improvement, when the validation MSE is not finite
(divergence), or at ``epochs``.
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path

import numpy as np
import torch

from ..errors import BiolabError, check_range
from ..nets import ScaledNet, VisionDNN
from ..nets.fronts import make_front
from ..nets.scaled import compress
from . import distributed
from .checkpoint import load_checkpoint, save_checkpoint
from .config import DEFAULTS, LR_SCHEDULES, recorded_options
from .dataset import ChunkedData, ChunkStream
from .motor import open_training_data
from .history import plot_curves, write_log
from .model_file import save_model

#: Configuration keys that must match for ``resume`` to continue a run (``epochs`` may grow).
_RESUME_KEYS = ("dataset", "n", "eye", "net", "batch", "lr", "lr_decay", "lr_schedule", "betas", "eps", "seed",
                "val_fraction", "min_delta", "buffer_chunks", "base_model", "front", "label_knee",
                "coordination_options", "objective", "init_model_digest")
#: What runs checkpointed before a key existed had, so that they still resume.
_LEGACY = {"front": "raw", "label_knee": 0.0, "lr_schedule": "inverse_time", "coordination_options": None,
           "objective": False, "init_model_digest": None}



def fit(dataset_dir, out_dir, eye: str = "left", net: dict | None = None, *,
        epochs: int = DEFAULTS["epochs"], batch: int = DEFAULTS["batch"], lr: float = DEFAULTS["lr"],
        lr_decay: float = DEFAULTS["lr_decay"], seed: int = DEFAULTS["seed"],
        patience: int = DEFAULTS["patience"], min_delta: float = DEFAULTS["min_delta"],
        val_fraction: float = DEFAULTS["val_fraction"], device: str = "cpu", resume: bool = True,
        pairs: int | None = None, buffer_chunks: int = DEFAULTS["buffer_chunks"],
        procs: int = 1, progress: bool = True, base_model=None, front: str = "raw",
        label_knee: float = 0.0, lr_schedule: str = "inverse_time",
        coordination_options: dict | None = None, objective: bool = False, init_model=None) -> Path:
    """Train a DNN on ``dataset_dir`` and return the path of the best model file.

    Parameters
    ----------
    dataset_dir
        A ``biolab.foveation/1`` zarr dataset (``biolab synth foveation``), a ``biolab.limb/1``
        one (``biolab synth limb``) or a ``biolab.motor/2`` one (``biolab synth motor``).
    out_dir
        Where the checkpoint, best model, log and plot go (see the module docstring).
    eye
        Which network of the dataset: for foveation and limb vision ``"left"`` or ``"right"``,
        whose ONVs (and labels) to learn; for motor data ``"voluntary"``, ``"reflex"`` or
        ``"coordination"``.
    net
        :class:`~biolab.nets.VisionDNN` keywords (``hidden``, ``activation``, ``init``); the input
        and output sizes come from the data; ``seed`` defaults to ``seed``. Default: the paper's.
        ``zero_output=True`` starts the output layer at zero and the labels' scaling about zero
        (the network's output 0 at first); the zero network is then epoch 0 of the run, the model
        file until an epoch beats it. Default: the dataset's ``zero_output`` (an objective reflex's).
    epochs, batch, lr, lr_decay, seed, patience, min_delta, val_fraction
        Upper bound on epochs; global batch size; Adam step size; Keras-style inverse-time decay
        of the step size per update (0: constant; with ``lr_schedule="inverse_time"``); seed of
        the split, order and initialisation;
        early stopping (module docstring); validation share. Defaults and the reading of the
        paper's Adam numbers: :mod:`biolab.train.config`.
    device
        Any torch device string (``"cpu"``, ``"cuda"``, ``"cuda:1"``, …).
    resume
        ``True`` continues a run found in ``out_dir`` (the configuration must match; ``epochs`` may
        grow); ``False`` refuses an ``out_dir`` that holds one.
    pairs
        Use only the first ``pairs`` pairs of the dataset (default all).
    buffer_chunks
        Decoded chunks shuffled together; bounds memory (:class:`~biolab.train.dataset.ChunkStream`).
    procs
        Local data-parallel processes (DDP over gloo on CPU); under ``torchrun`` leave it at 1.
    progress
        Show tqdm progress bars.
    base_model
        Motor reflex only: the voluntary model file whose predictions are subtracted from the
        labels (:mod:`biolab.train.motor`).
    front
        The fixed stage between the ONV and the network (:data:`biolab.nets.fronts.FRONTS`;
        default the paper's raw ONV).
    lr_schedule
        ``"inverse_time"`` (default) or ``"cosine"`` (:data:`biolab.train.config.LR_SCHEDULES`);
        a cosine run that resumes with more epochs stretches its schedule over them.
    label_knee
        Learn the labels compressed as ``k · asinh(y / k)`` (:mod:`biolab.nets.scaled`; label
        units, 0: plain MSE as the paper). The validation MSE is then that of the compressed
        labels (``_validate``).
    coordination_options
        Motor coordination DNN only: ``{"paced": bool, "task_weight": float, "loss": str}``
        (:func:`biolab.train.motor.coordination_options`).
    objective
        Motor voluntary DNN, or reflex with its ``base_model``: train it on the static
        optimisation's objective, as the coordination DNN, instead of fitting its labels
        (:class:`biolab.train.MotorData`).
    init_model
        A model file to start from (fine-tuning, e.g. a DAgger round on data its own executions
        produced): its weights, its input and output scaling, its architecture, front and label
        knee are the run's (``net``, ``front`` and ``label_knee`` must be left at their defaults
        or agree), and it is the run's epoch 0, so the model file is never worse on this
        dataset's validation split than the model it started from. Its digest is part of the
        configuration a resume must match.

    Returns
    -------
    Path
        ``out_dir / "model.pt"``, the best model (:func:`~biolab.train.load_model` reads it).
    """
    kwargs = dict(dataset_dir=str(dataset_dir), out_dir=str(out_dir), eye=eye, net=net, epochs=epochs,
                  batch=batch, lr=lr, lr_decay=lr_decay, seed=seed, patience=patience,
                  min_delta=min_delta, val_fraction=val_fraction, device=device, resume=resume,
                  pairs=pairs, buffer_chunks=buffer_chunks, progress=progress,
                  base_model=None if base_model is None else str(Path(base_model).resolve()),
                  front=front, label_knee=label_knee, lr_schedule=lr_schedule,
                  coordination_options=coordination_options, objective=bool(objective),
                  init_model=None if init_model is None else str(Path(init_model).resolve()))
    procs = check_range("training", "procs", procs, 1, 256, integer=True)
    # Validate in the parent so bad input is one line here, not a failure in N children.
    _check_out(Path(out_dir), _config(kwargs, _open(kwargs)), resume)
    if procs > 1:
        distributed.spawn(_train, procs, **kwargs)
    else:
        _train(**kwargs)
    return Path(out_dir) / "model.pt"


def _device(name: str) -> torch.device:
    try:
        dev = torch.device(name)
    except (RuntimeError, TypeError):
        raise BiolabError(f"device {name!r} is not a torch device; use e.g. cpu, cuda, cuda:1") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise BiolabError(f"device {name!r} asked for but torch sees no CUDA GPU; use --device cpu")
    if dev.type == "mps" and not torch.backends.mps.is_available():
        raise BiolabError(f"device {name!r} asked for but MPS is not available; use --device cpu")
    return dev


def _open(kw) -> ChunkedData:
    data = open_training_data(kw["dataset_dir"], kw["eye"], base_model=kw["base_model"],
                              coordination_options=kw["coordination_options"], objective=kw["objective"])
    if kw["pairs"] is not None:
        data.n = check_range("training", "pairs", kw["pairs"], 2, data.n, integer=True)
    return data


def _initial(kw, data: ChunkedData):
    """The warm start's model (``init_model``), checked against the data, or None."""
    if kw.get("init_model") is None:
        return None
    from .model_file import load_model

    model = load_model(kw["init_model"])
    trained = model.meta.get("config", {})
    if model.net.config["out_features"] != data.num_outputs or "net" not in trained:
        raise BiolabError(f"init_model {kw['init_model']}: a network of {model.net.config['out_features']} outputs "
                          f"{'' if 'net' in trained else 'not trained by biolab.train.fit '}cannot start a run on "
                          f"{data.title} ({data.num_outputs} outputs); give a model trained on such data")
    if model.front.out_features(data.num_features) != model.net.config["in_features"]:
        raise BiolabError(f"init_model {kw['init_model']} reads {model.net.config['in_features']} inputs after its "
                          f"{model.front.name!r} front, not {data.num_features} values of {data.path}")
    if bool(model.bounded) != bool(data.bounded):
        raise BiolabError(f"init_model {kw['init_model']}: {'bounded' if model.bounded else 'unbounded'} outputs, "
                          f"but {data.title} needs {'bounded' if data.bounded else 'unbounded'} ones")
    return model


def _config(kw, data: ChunkedData) -> dict:
    init = _initial(kw, data)
    if init is not None:
        trained = init.meta["config"]
        trained = {**_LEGACY, **trained}          # a model trained before a key existed had its default
        given = {"front": (kw["front"], "raw", trained["front"]),
                 "label_knee": (float(kw["label_knee"]), 0.0, float(trained["label_knee"]))}
        for name, (value, default, theirs) in given.items():
            if value != default and value != theirs:
                raise BiolabError(f"init_model fixes {name} at {theirs!r}; leave {name} out (got {value!r})")
        for key, value in (kw["net"] or {}).items():
            if key in ("hidden", "activation") and value != trained["net"][key]:
                raise BiolabError(f"init_model fixes the network's {key} at {trained['net'][key]!r}; leave net {key} out")
        kw = {**kw, "front": trained["front"], "label_knee": trained["label_knee"],
              "net": {**(kw["net"] or {}), "hidden": trained["net"]["hidden"], "activation": trained["net"]["activation"]}}
    for name, lo in (("epochs", 1), ("batch", 1), ("patience", 1), ("buffer_chunks", 1)):
        check_range("training", name, kw[name], lo, None, integer=True)
    check_range("training", "lr", kw["lr"], 0.0, 10.0)
    check_range("training", "lr_decay", kw["lr_decay"], 0.0, None)
    if kw["lr_schedule"] not in LR_SCHEDULES:
        raise BiolabError(f"unknown step-size schedule {kw['lr_schedule']!r}; choose one of {', '.join(LR_SCHEDULES)}")
    check_range("training", "min_delta", kw["min_delta"], 0.0, 1.0)
    net = dict(hidden=list(data.default_hidden), activation="relu", init="he_normal",
               seed=int(kw["seed"]), zero_output=bool(data.zero_output))
    unknown = set(kw["net"] or {}) - set(net)
    if unknown:
        raise BiolabError(f"unknown network option(s) {', '.join(sorted(unknown))}; "
                          f"allowed: {', '.join(net)}")
    net.update(kw["net"] or {})
    net["hidden"] = [int(h) for h in net["hidden"]]
    net["zero_output"] = bool(net["zero_output"])
    if net["zero_output"] and data.bounded:
        raise BiolabError(f"{data.title} outputs are bounded (a logistic of the network's output): a zero "
                          "output layer would start them at 0.5, not 0; give net zero_output=False")
    check_range("training", "label_knee", kw["label_knee"], 0.0, None)
    if data.bounded and kw["label_knee"]:
        raise BiolabError(f"{data.title} outputs are bounded activations: no label knee applies (give label_knee=0)")
    front = make_front(kw["front"])
    if front.name != "raw" and not data.shared_input_scale:
        raise BiolabError(f"the {front.name!r} front reads ONVs; {data.path} holds {data.title} inputs "
                          "(train it with front='raw')")
    return dict(dataset=str(Path(kw["dataset_dir"]).resolve()), n=data.n, eye=kw["eye"], net=net,
                front=front.name, label_knee=float(kw["label_knee"]),
                in_features=front.out_features(data.num_features), out_features=data.num_outputs,
                epochs=int(kw["epochs"]),
                batch=int(kw["batch"]), lr=float(kw["lr"]), lr_decay=float(kw["lr_decay"]),
                lr_schedule=kw["lr_schedule"],
                betas=list(DEFAULTS["betas"]), eps=DEFAULTS["eps"], seed=int(kw["seed"]),
                patience=int(kw["patience"]), min_delta=float(kw["min_delta"]),
                val_fraction=float(kw["val_fraction"]), buffer_chunks=int(kw["buffer_chunks"]),
                base_model=kw["base_model"],
                base_model_digest=None if data.base_model is None else data.base_model.digest,
                coordination_options=data.options, objective=bool(kw["objective"]),
                init_model=kw.get("init_model"),
                init_model_digest=None if init is None else init.digest)


def _check_out(out: Path, cfg: dict, resume: bool) -> dict | None:
    ckpt = load_checkpoint(out / "checkpoint.pt")
    if ckpt is None:
        return None
    if not resume:
        raise BiolabError(f"{out} already holds a training run (epoch {ckpt['epoch']}); pass --resume "
                          "(resume=True) to continue it, or choose another output folder")
    old = {**_LEGACY, **ckpt["config"]}
    old["coordination_options"] = recorded_options(old["coordination_options"])
    old["net"] = {"zero_output": False, **old["net"]}
    diff = [k for k in _RESUME_KEYS if json.dumps(old.get(k), sort_keys=True) != json.dumps(cfg.get(k), sort_keys=True)]
    if diff:
        raise BiolabError(f"{out} holds a run with another configuration ({', '.join(diff)} differ); "
                          "choose another output folder to train this one")
    return ckpt


def _standardization(data: ChunkedData, rows, front: str = "raw", knee: float = 0.0,
                     zero_output: bool = False) -> dict:
    """Per-feature input mean and scale, and per-output mean and spread, in one streamed pass,
    of the ``front``'s outputs and of the labels compressed by ``knee`` (what the network sees
    and learns); with ``zero_output`` the outputs are scaled about zero (mean 0, their RMS).

    Where the data say so (``shared_input_scale``: ONVs) the inputs share one scale, the
    root-mean-square of the per-photoreceptor spreads: scaling each photoreceptor by its own
    spread blew up the far periphery, which the sphere rarely reaches (spread ≈ 0.001, so a hit
    fed the first layer values of hundreds of σ and made the gradients spiky), and it would erase
    the irradiance ratios between photoreceptors and colour channels that a physical input
    carries. Inputs of mixed units (motor features) get their own spreads, floored at 1% of the
    mean spread so that a constant input stays 0 instead of dividing by zero. The inputs are
    those the training stream feeds (``ChunkedData.perturb``).
    """
    stage = make_front(front)
    width = stage.out_features(data.num_features)
    s1 = np.zeros(width); s2 = np.zeros(width)
    t1 = np.zeros(data.num_outputs); t2 = np.zeros(data.num_outputs); count = 0
    for i, r in enumerate(rows):
        if r.size:
            x, y, *_ = data.perturb(data.read_chunk(i, r), np.random.default_rng([i, 11]))
            x = stage(torch.from_numpy(x)).numpy().astype(np.float64)
            y = compress(torch.from_numpy(y).double(), knee).numpy()
            s1 += x.sum(0); s2 += (x * x).sum(0); t1 += y.sum(0); t2 += (y * y).sum(0)
            count += len(x)
    mean, tmean = s1 / count, t1 / count
    std = np.sqrt(np.maximum(s2 / count - mean ** 2, 0.0))
    tstd = np.sqrt(np.maximum(t2 / count - tmean ** 2, 0.0))
    if data.shared_input_scale:
        in_scale = np.full_like(std, max(float(np.sqrt(np.mean(std ** 2))), 1e-8))
    else:
        in_scale = np.maximum(std, max(0.01 * std.mean(), 1e-8))
    if data.bounded:       # a logistic output: the network's raw output is the logit itself
        tmean, tstd = np.zeros_like(tmean), np.ones_like(tstd)
    elif zero_output:      # a zero output layer must mean an output of 0: scale about zero
        tmean, tstd = np.zeros_like(tmean), np.sqrt(t2 / count)
    return dict(in_mean=mean, in_scale=in_scale,
                out_mean=tmean, out_scale=np.maximum(tstd, 1e-6))


def _validate(model: ScaledNet, stream: ChunkStream, ctx, device) -> float:
    """Validation MSE in the labels' units (deg² for foveation), averaged over samples and outputs;
    for a dataset with an ``objective`` (a coordination DNN's) that objective averaged over samples.

    With a label knee it is the MSE of the compressed labels (still in the labels' units), the
    quantity the network is trained on, so that the best epoch is the one that foveates best
    near the fovea rather than the one whose far-periphery errors happen to be smallest.

    Only samples whose input can predict the label count (``ChunkedData.informative``): a
    foveation pair whose ONV is all black (the sphere outside the field, or only its unlit side
    in view) carries a label nothing in the input predicts. Those were 0.7% of the default
    set's pairs but, with errors of tens of degrees, most of its validation MSE, so that early
    stopping and the best epoch followed how the network extrapolated on black retinas rather
    than how well it foveates (measured: the epoch picked that way was 0.40° off near the fovea,
    a later one 0.25°).
    """
    model.eval()
    sq, count = 0.0, 0
    objective = stream.data.objective
    with torch.no_grad():
        for x, y, *extra in stream.epoch(0):
            part = ctx.share(len(x))
            keep = stream.data.informative(x[part])
            xb = torch.from_numpy(x[part][keep]).to(device)
            yb = torch.from_numpy(y[part][keep]).to(device)
            if objective is not None:
                err = objective(model(xb), yb, *(torch.from_numpy(e[part][keep]).to(device) for e in extra))
            else:
                err = (compress(model(xb), model.knee) - compress(yb, model.knee)) ** 2
            sq += float(err.sum(dtype=torch.float64))
            count += err.numel()
    sq, count = ctx.all_sum([sq, count])
    return stream.data.validation_figure(sq / count) if count and math.isfinite(sq) else float("nan")


def _train(*, dataset_dir, out_dir, eye, net, epochs, batch, lr, lr_decay, seed, patience, min_delta,
           val_fraction, device, resume, pairs, buffer_chunks, progress, base_model, front,
           label_knee, lr_schedule, coordination_options, objective, init_model) -> None:
    from tqdm.auto import tqdm

    kw = locals().copy()
    kw.pop("tqdm")
    dev = _device(device)
    ctx = distributed.from_environment(dev)
    if dev.type == "cuda" and dev.index is None and ctx.world > 1:
        dev = torch.device("cuda", int(os.environ.get("LOCAL_RANK", ctx.rank)))   # one GPU per process
    out = Path(out_dir)
    data = _open(kw)
    cfg = _config(kw, data)
    ckpt = _check_out(out, cfg, resume)
    split = data.split(cfg["seed"], cfg["val_fraction"])
    train = ChunkStream(data, split.train, cfg["batch"], seed=cfg["seed"], buffer_chunks=cfg["buffer_chunks"],
                        perturb=True)
    val = ChunkStream(data, split.val, max(cfg["batch"], 1024), shuffle=False,
                      buffer_chunks=cfg["buffer_chunks"])
    init = None if ckpt else _initial(kw, data)
    if init is not None:            # the warm start keeps the scaling its weights were trained with
        stats = {k: getattr(init, k).tolist() for k in ("in_mean", "in_scale", "out_mean", "out_scale")}
    else:
        stats = ckpt["stats"] if ckpt else {k: v.tolist() for k, v in _standardization(
            data, split.train, cfg["front"], cfg["label_knee"], cfg["net"]["zero_output"]).items()}
    dnn = VisionDNN(cfg["in_features"], data.num_outputs, hidden=cfg["net"]["hidden"], activation=cfg["net"]["activation"],
                    init=cfg["net"]["init"], seed=cfg["net"]["seed"])
    if init is not None:
        dnn.load_state_dict(init.net.state_dict())
    elif cfg["net"]["zero_output"]:
        torch.nn.init.zeros_(dnn.linears[-1].weight), torch.nn.init.zeros_(dnn.linears[-1].bias)
    model = ScaledNet(dnn, stats["in_mean"], stats["in_scale"], stats["out_mean"], stats["out_scale"],
                      front=cfg["front"], knee=cfg["label_knee"], bounded=data.bounded, pace=data.pace).to(dev)
    opt = torch.optim.Adam(model.net.parameters(), lr=cfg["lr"], betas=tuple(cfg["betas"]), eps=cfg["eps"])
    decay, total = cfg["lr_decay"], max(cfg["epochs"] * len(train), 1)
    if cfg["lr_schedule"] == "cosine":
        rate = lambda step: 0.5 * (1.0 + math.cos(math.pi * min(step, total) / total))  # noqa: E731
    else:
        rate = lambda step: 1.0 / (1.0 + decay * step)  # noqa: E731
    sched = torch.optim.lr_scheduler.LambdaLR(opt, rate)
    history, best, bad, stopped = [], {"val_mse": math.inf, "epoch": 0}, 0, None
    if ckpt:
        # A run restored with the configuration it was started with; only epochs may grow.
        model.load_state_dict(ckpt["model"])
        opt.load_state_dict(ckpt["optim"])
        sched.load_state_dict(ckpt["sched"])
        history, best, bad, stopped = ckpt["history"], ckpt["best"], ckpt["bad_epochs"], ckpt["stopped"]
        if stopped == "epochs" and cfg["epochs"] > len(history):
            stopped = None
    cfg["stats_samples"] = train.num_rows
    meta = dict(config=cfg, dataset_attrs=data.attrs, eye=eye, units=data.units,
                outputs=list(data.outputs), split=dict(train=split.num_train, val=split.num_val))
    step = model.net
    if ctx.world > 1:
        from torch.nn.parallel import DistributedDataParallel

        step = DistributedDataParallel(model.net, device_ids=[dev.index] if dev.type == "cuda" else None)
    if ctx.main:
        out.mkdir(parents=True, exist_ok=True)
        for stale in out.glob(".*.tmp"):       # a write cut short by a kill; its target is intact
            stale.unlink()
        (out / "config.json").write_text(json.dumps(cfg, indent=1))
    bar = tqdm(total=cfg["epochs"], initial=len(history), desc=f"train {eye}", unit="epoch",
               disable=not (progress and ctx.main), dynamic_ncols=True)
    if (cfg["net"]["zero_output"] or cfg["init_model_digest"]) and not history:
        # epoch 0, the zero output's or the warm start's score: a later epoch is kept only if it does better
        best = {"val_mse": _validate(model, val, ctx, dev), "epoch": 0}
        if ctx.main:
            save_model(out / "model.pt", model, {**meta, "best": best, "epochs_run": 0, "stopped": None})
    first = len(history)
    for epoch in range(first, cfg["epochs"]):
        if stopped:
            break
        model.train()
        t0, sq, count = time.perf_counter(), 0.0, 0
        batches = tqdm(train.epoch(epoch), total=len(train), desc=f"epoch {epoch + 1}", unit="batch",
                       leave=False, disable=not (progress and ctx.main), dynamic_ncols=True)
        for x, y, *extra in batches:
            part = ctx.share(len(x))
            xb = torch.from_numpy(x[part]).to(dev, non_blocking=True)
            yb = torch.from_numpy(y[part]).to(dev, non_blocking=True)
            if data.objective is not None:
                err = data.objective(model.decode(step(model.standardize(xb)), xb), yb,
                                     *(torch.from_numpy(e[part]).to(dev, non_blocking=True) for e in extra))
                per_sample = 1
            else:
                err = (step(model.standardize(xb)) - model.encode(yb)) ** 2
                per_sample = yb.shape[1]
            # Sum over this share / global count × world: DDP's mean over processes is then the
            # global batch's MSE (or objective) whatever the shares' sizes.
            loss = err.sum() * (ctx.world / (len(x) * per_sample))
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sched.step()
            sq += float(err.detach().sum(dtype=torch.float64)); count += err.numel()
        seconds = time.perf_counter() - t0
        sq, count = ctx.all_sum([sq, count])
        val_mse = _validate(model, val, ctx, dev)
        improved = math.isfinite(val_mse) and val_mse < best["val_mse"] * (1.0 - cfg["min_delta"])
        is_best = math.isfinite(val_mse) and val_mse < best["val_mse"]
        if is_best:
            best = {"val_mse": val_mse, "epoch": epoch + 1}
        bad = 0 if improved else bad + 1
        history.append(dict(epoch=epoch + 1, train_loss=sq / count, val_mse=val_mse,
                            val_rmse_deg=math.sqrt(val_mse) if math.isfinite(val_mse) else float("nan"),
                            best=is_best, lr=opt.param_groups[0]["lr"], seconds=seconds,
                            samples_per_s=train.num_rows / seconds))
        if not math.isfinite(val_mse):
            stopped = "diverged"
        elif bad >= cfg["patience"]:
            stopped = "early_stopping"
        elif epoch + 1 >= cfg["epochs"]:
            stopped = "epochs"
        if ctx.main:
            meta.update(best=best, epochs_run=len(history), stopped=stopped)
            if is_best or not (out / "model.pt").exists():
                save_model(out / "model.pt", model, meta)
            write_log(out / "log.csv", history)
            save_checkpoint(out / "checkpoint.pt", dict(
                config=cfg, epoch=epoch + 1, model=model.state_dict(), optim=opt.state_dict(),
                sched=sched.state_dict(), history=history, best=best, bad_epochs=bad,
                stopped=stopped, stats=stats))
            bar.update(1)
            bar.set_postfix(val_mse=f"{val_mse:.4g}", best=f"{best['val_mse']:.4g}")
        ctx.barrier()
    bar.close()
    if ctx.main and len(history) > first:
        _plot(out, history, data.title)
    if ctx.main and progress:
        what = (f"objective {best['val_mse']:.4g}" if data.objective is not None
                else f"MSE {best['val_mse']:.4g} {data.units}²")
        tqdm.write(f"{eye}: {len(history)} epochs, best validation {what} "
                   f"(epoch {best['epoch']}), stopped: {stopped}; model {out / 'model.pt'}")


def _plot(out: Path, history: list[dict], title: str) -> None:
    from ..viz import save_png

    save_png(plot_curves({title: [h["val_mse"] for h in history]}, title=f"validation MSE ({title})"),
             out / "val_mse.png", dpi=100)
