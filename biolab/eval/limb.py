"""The limb vision DNNs at work: :class:`LimbVision` for the control loop, :func:`evaluate_limb` for the error table.

:class:`LimbVision` holds any of the 8 limb vision DNNs (4 complexes × 2 eyes) and turns both
eyes' ONVs of one vision frame into each complex's estimated discrepancy, the mean of its eyes'
estimates (the paper averages the left and right networks' outputs)::

    vision = LimbVision.load(["runs/limb_left/model.pt", "runs/limb_right/model.pt"])
    vision.estimate(onv_left, onv_right)     # {"left_arm": array([dx, dy, dz])}, metres, world

:func:`evaluate_limb` measures the networks on samples they never saw (a new seed of the same
synthesis) and returns a :class:`LimbEval` table: the error per axis (median and 95th
percentile of |estimate − label|, cm), along the cyclopean line of sight (*depth*: the
component along the unit vector from the midpoint of the eyes to the target, which one eye's
retina sees least) and across it, the 3D error, and R² per axis, for the left eye, the right
eye, their mean, and a baseline that sees nothing (the training labels' mean).
"""

from __future__ import annotations

import json
from functools import cached_property
from pathlib import Path

import numpy as np

from ..errors import BiolabError, check_range

#: Defaults of the evaluation, in one place.
DEFAULT_N = 500
BATCH = 256
METHODS = ("left", "right", "both", "baseline")
METHOD_NAMES = {"left": "left eye", "right": "right eye", "both": "both eyes (mean)",
                "baseline": "training mean (no vision)"}
AXES = ("x", "y", "z", "depth", "across", "3d")
#: The "near" row: samples whose true discrepancy is shorter (m), where a reach ends and the estimate matters most.
NEAR_M = 0.10


def _complex_of(model) -> str:
    attrs = model.meta.get("dataset_attrs", {})
    if attrs.get("format") != "biolab.limb/1":
        raise BiolabError(f"a model trained on {attrs.get('format')!r} is not a limb vision DNN; "
                          "train one with `biolab train limb DATA -o OUT --eye left`")
    return attrs["complex"]


class LimbVision:
    """Limb vision DNNs of any complexes and eyes, evaluated together (one stacked product per layer).

    Parameters
    ----------
    models:
        Loaded limb vision models (:func:`biolab.train.load_model`): a list (each model's
        ``meta`` says its eye and complex) or a dict ``{(eye, complex): model}``. At most one per
        eye and complex; all of one architecture.

    Examples
    --------
    >>> vision = LimbVision.load(paths)                       # doctest: +SKIP
    >>> vision.estimate(onv_left, onv_right)["left_arm"]      # (3,) metres, mean of both eyes
    """

    def __init__(self, models):
        items = list(models.items()) if isinstance(models, dict) else [
            ((m.meta.get("eye"), _complex_of(m)), m) for m in models]
        if not items:
            raise BiolabError("LimbVision needs at least one limb vision model")
        self.keys = []
        for (eye, complex), model in items:
            if eye not in ("left", "right"):
                raise BiolabError(f"a limb vision model's eye must be 'left' or 'right', not {eye!r}")
            if (eye, complex) in self.keys:
                raise BiolabError(f"two {eye}-eye models for the {complex}; give one per eye and complex")
            self.keys.append((eye, complex))
        self.models = [m for _, m in items]
        self.inputs = [0 if eye == "left" else 1 for eye, _ in self.keys]

    @cached_property
    def stack(self):
        """The networks as one :class:`biolab.nets.VisionStack`, made on first use (a loop that
        runs them in its own stack never makes it)."""
        from ..nets import VisionStack

        return VisionStack(self.models)

    @classmethod
    def load(cls, paths, device: str = "cpu") -> "LimbVision":
        """From model files (``biolab train limb`` runs' ``model.pt``)."""
        from ..train import load_model

        return cls([load_model(p, device=device) for p in paths])

    @property
    def complexes(self) -> tuple[str, ...]:
        """The complexes estimated, in the order first given."""
        return tuple(dict.fromkeys(c for _, c in self.keys))

    def rms_error(self) -> dict:
        """Each complex's expected error per axis (m): the root of its networks' best validation
        MSE (the mean over its eyes; a model trained before the MSE was recorded has none)."""
        out = {}
        for (eye, complex), model in zip(self.keys, self.models):
            mse = (model.meta.get("best") or {}).get("val_mse")
            if mse is None or not np.isfinite(mse):
                raise BiolabError(f"the {eye}-eye {complex} limb vision model records no validation MSE; "
                                  "retrain it with `biolab train limb`")
            out.setdefault(complex, []).append(float(np.sqrt(mse)))
        return {c: float(np.mean(v)) for c, v in out.items()}

    def by_complex(self, outputs) -> dict:
        """The networks' outputs, one per model in :attr:`models` order, as ``{complex: {eye: output}}``
        (for a stack that runs these networks beside others, as the cannon loop's does)."""
        result = {}
        for (eye, complex), o in zip(self.keys, outputs):
            result.setdefault(complex, {})[eye] = o
        return result

    def estimate_eyes(self, onv_left, onv_right) -> dict:
        """Each network's estimate: ``{complex: {eye: (3,) or (B, 3)}}`` metres.

        Parameters
        ----------
        onv_left, onv_right:
            Both eyes' ONVs of the same instants, ``(F,)`` or ``(B, F)``, as rendered (float32 or
            float16). An eye none of the networks reads may be ``None``.
        """
        import torch

        single = None
        onvs = []
        for name, onv in (("onv_left", onv_left), ("onv_right", onv_right)):
            if onv is None:
                onvs.append(None)
                continue
            a = np.asarray(onv, dtype=np.float32)
            if a.ndim not in (1, 2) or not np.isfinite(a).all():
                raise BiolabError(f"LimbVision: {name} must be finite ONVs (F,) or (B, F); got shape {a.shape}")
            single = a.ndim == 1 if single is None else single
            onvs.append(np.atleast_2d(a))
        for e, (eye, complex) in zip(self.inputs, self.keys):
            if onvs[e] is None:
                raise BiolabError(f"LimbVision: the {eye}-eye {complex} network needs onv_{eye}")
        x = torch.from_numpy(np.stack([onvs[e] for e in self.inputs]))
        return self.by_complex([o.numpy().astype(float)[0] if single else o.numpy().astype(float)
                                for o in self.stack(x)])

    def estimate(self, onv_left, onv_right) -> dict:
        """Each complex's discrepancy estimate, the mean of its eyes' networks: ``{complex: (3,) or (B, 3)}``.

        End effector minus target, metres, MuJoCo world frame (as the networks were trained).
        """
        return _eye_mean(self.estimate_eyes(onv_left, onv_right))

    def discrepancies(self, outputs) -> dict:
        """:meth:`estimate` from the networks' outputs (:meth:`by_complex`'s argument): ``{complex: mean}``."""
        return _eye_mean(self.by_complex(outputs))

    def __repr__(self) -> str:
        return f"LimbVision({', '.join(f'{c} ({e})' for e, c in self.keys)})"


def _eye_mean(by_complex: dict) -> dict:
    return {c: np.mean(list(by_eye.values()), axis=0) for c, by_eye in by_complex.items()}


def errors(estimate: np.ndarray, label: np.ndarray, target: np.ndarray, eyes: np.ndarray) -> dict:
    """Error components ``(n,)`` per :data:`AXES`, metres.

    ``depth`` is the signed error along the cyclopean line of sight (unit vector from the
    midpoint of the two eyes, ``eyes`` (n, 2, 3), to the target), ``across`` the length of the
    error's component perpendicular to it, ``3d`` the whole error's length.
    """
    e = np.asarray(estimate, float) - np.asarray(label, float)
    sight = np.asarray(target, float) - np.asarray(eyes, float).mean(axis=1)
    sight /= np.linalg.norm(sight, axis=1, keepdims=True)
    depth = (e * sight).sum(axis=1)
    return {"x": e[:, 0], "y": e[:, 1], "z": e[:, 2], "depth": depth,
            "across": np.linalg.norm(e - depth[:, None] * sight, axis=1), "3d": np.linalg.norm(e, axis=1)}


def _summary(err: dict, truth: dict, near: np.ndarray) -> dict:
    out = {"3d_near": {"median_cm": 100 * float(np.median(err["3d"][near])) if near.any() else None,
                       "p95_cm": 100 * float(np.percentile(err["3d"][near], 95)) if near.any() else None,
                       "count": int(near.sum())}}
    for axis in AXES:
        a = np.abs(err[axis])
        row = {"median_cm": 100 * float(np.median(a)), "p95_cm": 100 * float(np.percentile(a, 95))}
        if axis in truth:
            # R² against the labels' own spread on these samples: 0 is what their own mean gets.
            t = truth[axis]
            row["r2"] = float(1 - np.sum(err[axis] ** 2) / max(np.sum((t - t.mean()) ** 2), 1e-30))
        out[axis] = row
    return out


class LimbEval:
    """The error table of an evaluation (:func:`evaluate_limb`); displays itself in a notebook.

    Attributes
    ----------
    result:
        The JSON-ready dict: ``complex``, ``n``, ``data`` (its folder and seed), ``trained_on``,
        ``methods`` ({method: {axis: {median_cm, p95_cm[, r2]}}}), ``label`` (the labels' own
        median and 95th percentile magnitude per axis, cm), ``fixation_error_median_deg`` (left,
        right); each
        method's ``3d_near`` is its 3D error on the samples whose true discrepancy is under ``near_m``.
    estimates:
        {method: (n, 3)} the estimates, and ``label``/``target``/``eyes`` arrays, for plots.
    """

    def __init__(self, result: dict, arrays: dict | None = None):
        self.result, self.arrays = result, arrays or {}

    def to_json(self, path=None) -> str:
        """The result as JSON text (written to ``path`` if given)."""
        text = json.dumps(self.result, indent=1)
        if path is not None:
            Path(path).write_text(text + "\n")
        return text

    def markdown(self) -> str:
        """The table: rows the error components, columns the methods, median / 95th percentile in cm."""
        r = self.result
        cols = [m for m in METHODS if m in r["methods"]]
        names = {"x": "Δx", "y": "Δy", "z": "Δz (up)", "depth": "depth (along the cyclopean line of sight)",
                 "across": "across the line of sight (length)", "3d": "3D error (length)"}
        lines = [f"{r['complex']}: {r['n']} unseen samples ({r['data']}), |estimate − label|, "
                 "median / 95th percentile (cm); R² per axis", "",
                 "| error | " + " | ".join(METHOD_NAMES[c] for c in cols) + " | labels' own size |",
                 "|---|" + "---|" * (len(cols) + 1)]
        for axis in AXES:
            cells = []
            for c in cols:
                s = r["methods"][c][axis]
                cells.append(f"{s['median_cm']:.1f} / {s['p95_cm']:.1f}" + (f" (R² {s['r2']:.2f})" if "r2" in s else ""))
            lab = r["label"].get(axis)
            cells.append("—" if lab is None else f"{lab['median_cm']:.1f} / {lab['p95_cm']:.1f}")
            lines.append(f"| {names[axis]} | " + " | ".join(cells) + " |")
        near = [r["methods"][c]["3d_near"] for c in cols]
        if near[0]["count"]:
            lines.append(f"| 3D error, true discrepancy under {100 * r['near_m']:.0f} cm ({near[0]['count']} samples) | "
                         + " | ".join(f"{s['median_cm']:.1f} / {s['p95_cm']:.1f}" for s in near) + " | — |")
        fix = r["fixation_error_median_deg"]
        lines += ["", f"Fixation error of the eyes when rendered, median: left {fix[0]:.2f}°, right {fix[1]:.2f}° "
                  f"({r['foveation']} foveation). Models trained on {r['trained_on']}."]
        return "\n".join(lines)

    def _repr_markdown_(self) -> str:
        return self.markdown()

    def figure(self):
        """Estimated against true discrepancy per axis (both eyes' mean), and the depth error."""
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        a = self.arrays
        fig = Figure(figsize=(13, 3.4))
        FigureCanvasAgg(fig)
        if "both" not in a:
            return fig
        est, lab = a["both"], a["label"]
        for k, name in enumerate(("Δx", "Δy", "Δz")):
            ax = fig.add_subplot(1, 4, k + 1)
            ax.scatter(100 * lab[:, k], 100 * est[:, k], s=3, alpha=0.5)
            lim = 100 * np.abs(lab[:, k]).max() * 1.05
            ax.plot([-lim, lim], [-lim, lim], "k--", lw=0.8)
            ax.set(title=f"{name} (both eyes)", xlabel="true (cm)", ylabel="estimated (cm)")
        ax = fig.add_subplot(1, 4, 4)
        for m in ("left", "right", "both"):
            if m in a:
                d = errors(a[m], lab, a["target"], a["eyes"])["depth"]
                ax.hist(100 * d, bins=40, histtype="step", label=METHOD_NAMES[m])
        ax.set(title="depth error", xlabel="estimate − label along the line of sight (cm)")
        ax.legend(fontsize=7)
        fig.suptitle(f"{self.result['complex']}: {self.result['n']} unseen samples", fontsize=9)
        fig.tight_layout()
        return fig

    def _repr_png_(self) -> bytes:
        from ..viz import figure_png

        return figure_png(self.figure())

    def __repr__(self) -> str:
        both = self.result["methods"].get("both") or next(iter(self.result["methods"].values()))
        return (f"LimbEval({self.result['complex']}, {self.result['n']} samples: 3D error median "
                f"{both['3d']['median_cm']:.1f} cm, depth {both['depth']['median_cm']:.1f} cm)")


def _eval_data(models: dict, data_or_seed, n: int, out_dir, progress: bool) -> Path:
    """The folder of the evaluation samples: a given dataset, or one made with a new seed."""
    from ..data.limb import LimbSynthConfig, synthesize_limb

    attrs = next(iter(models.values())).meta["dataset_attrs"]
    trained_seed = int(attrs["seeds"]["data"])
    seed = None
    if isinstance(data_or_seed, (int, np.integer)) or (isinstance(data_or_seed, str) and data_or_seed.isdigit()):
        seed = int(data_or_seed)
    if seed is None:
        path = Path(data_or_seed)
        if not path.is_dir():
            raise BiolabError(f"{data_or_seed} is neither a limb vision dataset folder nor a seed (a non-negative integer)")
        from ..train.limb import LimbData

        theirs = LimbData(path).attrs
        if theirs["complex"] != attrs["complex"]:
            raise BiolabError(f"{path} holds {theirs['complex']} samples; the models estimate the {attrs['complex']}")
        if int(theirs["seeds"]["data"]) == trained_seed:
            raise BiolabError(f"{path} has the training data's seed {trained_seed}: its samples are the training "
                              "samples; give a new seed or a dataset made with one")
        return path
    if seed == trained_seed:
        raise BiolabError(f"seed {seed} made the training data; give another seed for unseen samples")
    if out_dir is None:
        raise BiolabError("evaluating on a new seed makes a dataset: give an output folder")
    fov = attrs["foveation"]
    models_fov = tuple(attrs.get("foveation_models") or ()) or None
    if fov["mode"] != "ideal":
        cfg = LimbSynthConfig(complex=attrs["complex"], seed=seed, chunk=int(attrs["chunk"]), spp=int(attrs["spp"]),
                              foveation=models_fov, saccades=int(fov["saccades"]), perturb_deg=float(fov["perturb_deg"]))
        if cfg.foveation_identity() != fov:
            raise BiolabError("the training data's foveation DNNs changed since (their sha256 differ); "
                              "evaluate on a dataset made with the same ones")
    else:
        cfg = LimbSynthConfig(complex=attrs["complex"], seed=seed, chunk=int(attrs["chunk"]), spp=int(attrs["spp"]))
    return synthesize_limb(Path(out_dir) / f"data_seed{seed}", n, cfg, progress=progress)


def evaluate_limb(model_left, model_right, data_or_seed, n: int | None = None, out_dir=None,
                  progress: bool = True) -> LimbEval:
    """Measure a complex's limb vision DNNs on samples they never saw.

    Parameters
    ----------
    model_left, model_right:
        Loaded models (:func:`biolab.train.load_model`) of the left and right eye, same complex;
        either may be ``None`` (then no average of both eyes).
    data_or_seed:
        A ``biolab.limb/1`` dataset folder made with another seed than the training data, or a
        new seed: ``n`` samples of the training data's configuration are synthesised with it
        into ``out_dir/data_seed<seed>`` (resumable).
    n:
        Samples to evaluate: the dataset's first ``n`` (default all), or ``n`` new ones (default
        :data:`DEFAULT_N`).
    out_dir:
        Where ``limb_eval.json``, ``limb_eval.md`` and ``limb_eval.png`` go (and new samples); None:
        nothing written (a dataset folder must then be given).
    progress:
        Show progress bars.

    Returns
    -------
    LimbEval
    """
    from ..train.limb import LimbData

    models = {e: m for e, m in (("left", model_left), ("right", model_right)) if m is not None}
    if not models:
        raise BiolabError("give at least one limb vision model (left and/or right)")
    complexes = {e: _complex_of(m) for e, m in models.items()}
    for eye, m in models.items():
        if m.meta.get("eye") != eye:
            raise BiolabError(f"the {eye} model was trained on the {m.meta.get('eye')!r} eye; give MODEL_LEFT MODEL_RIGHT")
    if len(set(complexes.values())) != 1:
        raise BiolabError(f"the models estimate different complexes ({complexes}); evaluate one complex at a time")
    if n is not None:
        n = check_range("eval limb", "n", n, 1, 10**8, integer=True)
    path = _eval_data(models, data_or_seed, n or DEFAULT_N, out_dir, progress)
    data = LimbData(path)
    n = data.n if n is None else n
    if data.n < n:
        raise BiolabError(f"{path} holds {data.n} complete samples; ask for at most --n {data.n}")
    vision = LimbVision({(e, complexes[e]): m for e, m in models.items()})
    g = data.group
    label = np.asarray(g["label"][:n], float)
    target, eyes = np.asarray(g["target"][:n], float), np.asarray(g["eyes"][:n], float)
    est = {e: np.empty((n, 3)) for e in models}
    for s in range(0, n, BATCH):
        onv = np.asarray(g["onv"][s:min(n, s + BATCH)])
        by_eye = vision.estimate_eyes(onv[:, 0] if "left" in models else None, onv[:, 1] if "right" in models else None)
        for e, v in next(iter(by_eye.values())).items():
            est[e][s:s + len(v)] = v
    if len(models) == 2:
        est["both"] = (est["left"] + est["right"]) / 2
    train_mean = next(iter(models.values())).out_mean.numpy().astype(float)
    est["baseline"] = np.broadcast_to(train_mean, label.shape)
    zero = np.zeros_like(label)
    truth = errors(label, zero, target, eyes)   # the labels' own components: what is to be estimated
    truth_signed = {k: truth[k] for k in ("x", "y", "z", "depth")}
    attrs = next(iter(models.values())).meta["dataset_attrs"]
    result = {"complex": data.attrs["complex"], "n": n, "data": str(path), "seed": int(data.attrs["seeds"]["data"]),
              "trained_on": f"{attrs['n']} samples of seed {attrs['seeds']['data']}",
              "foveation": data.attrs["foveation"]["mode"],
              "fixation_error_median_deg": np.median(np.asarray(g["fixation_error"][:n], float), axis=0).tolist(),
              "models": {e: {k: m.meta.get(k) for k in ("eye", "best", "epochs_run", "stopped")} for e, m in models.items()},
              "near_m": NEAR_M,
              "methods": {m: _summary(errors(est[m], label, target, eyes), truth_signed, truth["3d"] < NEAR_M)
                          for m in METHODS if m in est},
              "label": {k: {"median_cm": 100 * float(np.median(np.abs(v))), "p95_cm": 100 * float(np.percentile(np.abs(v), 95))}
                        for k, v in truth.items()}}
    table = LimbEval(result, {**{m: est[m] for m in est}, "label": label, "target": target, "eyes": eyes})
    if out_dir is not None:
        write(table, out_dir)
    return table


def write(table: LimbEval, out_dir) -> dict:
    """Write ``limb_eval.json``, ``limb_eval.md`` and ``limb_eval.png`` into ``out_dir``."""
    from ..viz import save_png

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    table.to_json(out / "limb_eval.json")
    (out / "limb_eval.md").write_text(table.markdown() + "\n")
    save_png(table.figure(), out / "limb_eval.png")
    return {k: out / f"limb_eval.{k}" for k in ("json", "md", "png")}
