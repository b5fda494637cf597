"""Closed-loop foveation: saccade after saccade onto targets the networks never saw.

For every target (:data:`biolab.data.targets.EVAL_RANGES`: new seeds; radii just outside the
training range on both sides, 3.5–5 cm and 10–12 cm; saturated red, green, blue and yellow
spheres where training saw greys and pale tints; initial eccentricity uniform in 0–80°), each
eye starts at its drawn gaze; a *policy* maps the eye's ONV to (Δθ, Δφ) and the eye turns by it; the retina is
rendered again at the new gaze, and so on. The error after saccade s is the angle between the
gaze and the line from the eye to the sphere's centre. Policies: the trained network(s), and in
the same run on the same targets and render seeds the non-learned centroid baselines
(:mod:`biolab.eval.baseline`).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..data.targets import (EVAL_ECC_POWER, EVAL_EXCLUDE_RADIUS_M, EVAL_RANGES, angular_error_deg, sample_targets,
                            wrap_deg)
from ..errors import BiolabError, check_range

#: Defaults of the evaluation, in one place.
DEFAULT_N = 2000
DEFAULT_SEED = 1_000_003        # not a training seed: the generators below are spawned apart anyway
DEFAULT_SACCADES = 3
BINS_DEG = (0, 2, 5, 10, 20, 30, 45, 60, 80)
WITHIN_DEG = 60.0               # the bar: median error <= 0.5 deg after 3 saccades within 60 deg
BAR_DEG = 0.5


def network_policy(model, batch: int = 512, int8: bool = False):
    """A policy from a loaded model (raw ONVs (B, F) → (B, 2) degrees).

    ``int8`` evaluates it as the control loop's fast path does, through
    :class:`biolab.nets.QuantizedVisionStack` (int8 first layer, bfloat16 product).
    """
    import torch

    if int8:
        from ..nets import QuantizedVisionStack

        stack = QuantizedVisionStack([model], [0])
        forward = lambda x: stack(x[None])[0]
    else:
        forward = model

    def policy(onv, gaze):
        out = []
        with torch.no_grad():
            for i in range(0, len(onv), batch):
                out.append(forward(torch.from_numpy(np.ascontiguousarray(onv[i:i + batch], dtype=np.float32))).numpy())
        return np.concatenate(out).astype(float)

    return policy


def renderer_for(attrs: dict, batch: int = 256, spp: int | None = None):
    """A PairRenderer with the retina, scene and variant of the dataset ``attrs``."""
    from ..data.body_scene import BODY_SCENE
    from ..data.synthesis import PairRenderer

    if attrs.get("scene") == BODY_SCENE:
        raise BiolabError("these networks were trained on the body scene, where targets move with the body: "
                          "evaluate them in the cannon loop (biolab run cannon --left MODEL --right MODEL)")
    return PairRenderer(batch=batch, spp=spp or int(attrs["spp"]), layout=attrs["layout"],
                        layout_params=attrs.get("layout_params") or {}, retina_seed=int(attrs["seeds"]["retina"]),
                        scene=attrs["scene"], variant=attrs.get("variant"))


def closed_loop(renderer, policies: dict, n: int = DEFAULT_N, seed: int = DEFAULT_SEED,
                saccades: int = DEFAULT_SACCADES, ranges=None, exclude_radius=EVAL_EXCLUDE_RADIUS_M,
                progress: bool = True) -> dict:
    """Run every policy on the same targets; return raw per-target errors.

    Parameters
    ----------
    renderer:
        A :class:`~biolab.data.synthesis.PairRenderer` (the training retina).
    policies:
        ``{name: {"left": f, "right": f}}`` (either eye may be missing); ``f(onv (m, F), gaze
        (m, 2)) -> (m, 2)`` saccades in degrees. A policy may also take a third argument, the
        dict of ground truth (tests use it for an oracle).
    n, seed, saccades:
        Targets, the seed of targets and render noise, saccades per target.
    ranges, exclude_radius:
        Target randomisation (default :data:`EVAL_RANGES` with uniform eccentricity) and the
        radii refused (default: the training range).

    Returns
    -------
    dict
        ``eccentricity`` (n, 2) initial, ``errors[name][eye]`` (saccades + 1, n) degrees (row 0:
        before the first saccade), ``targets`` (the drawn truth).
    """
    from dataclasses import replace

    from tqdm.auto import tqdm

    n = check_range("eval", "n", n, 1, 10**8, integer=True)
    saccades = check_range("eval", "saccades", saccades, 1, 100, integer=True)
    ranges = replace(EVAL_RANGES, ecc_power=EVAL_ECC_POWER) if ranges is None else ranges
    ss = np.random.SeedSequence(seed, spawn_key=(7,))        # apart from training's (seed, k) streams
    rng = np.random.default_rng(ss)
    truth = sample_targets(rng, n, ranges, exclude_radius=exclude_radius)
    per = renderer.pairs_per_call
    calls = -(-n // per)
    seeds = rng.integers(0, 2**32, size=(saccades, calls))
    colors = rng.integers(0, len(ranges.colors), size=calls)
    eyes = {"left": 0, "right": 1}
    errors = {}
    bar = tqdm(total=len(policies) * saccades * calls, desc="eval foveation", unit="batch", disable=not progress)
    for name, pol in policies.items():
        unknown = set(pol) - set(eyes)
        if unknown:
            raise BiolabError(f"policy {name!r}: eyes must be 'left'/'right', got {sorted(unknown)}")
        gaze = truth["gaze"].copy()
        err = [angular_error_deg(truth["target"], gaze)]
        for s in range(saccades):
            for c in range(calls):
                sl = slice(c * per, min(n, (c + 1) * per))
                onv = renderer.render(truth["target"][sl], truth["radius"][sl], gaze[sl], seeds[s, c:c + 1],
                                      color=ranges.colors[colors[c]])
                for eye, f in pol.items():
                    e = eyes[eye]
                    sub = {k: v[sl] for k, v in truth.items()}
                    args = (onv[:, e], gaze[sl, e]) + ((dict(sub, gaze=gaze[sl], eye=e),)
                                                       if getattr(f, "wants_truth", False) else ())
                    delta = np.asarray(f(*args), dtype=float)
                    gaze[sl, e, 0] = wrap_deg(gaze[sl, e, 0] + delta[:, 0])
                    gaze[sl, e, 1] = np.clip(gaze[sl, e, 1] + delta[:, 1], -89.9, 89.9)
                bar.update()
            err.append(angular_error_deg(truth["target"], gaze))
        errors[name] = {eye: np.stack(err)[:, :, eyes[eye]] for eye in pol}
    bar.close()
    return {"eccentricity": truth["eccentricity"], "errors": errors, "targets": truth, "n": n, "seed": seed,
            "saccades": saccades, "ranges": ranges.to_dict()}


def summarise(raw: dict, bins=BINS_DEG, within: float = WITHIN_DEG) -> dict:
    """Median and 95th percentile of the error after each saccade, per eccentricity bin and within ``within``."""
    out = {"n": raw["n"], "seed": raw["seed"], "bins_deg": list(bins), "within_deg": within, "bar_deg": BAR_DEG,
           "ranges": raw["ranges"], "methods": {}}
    for name, by_eye in raw["errors"].items():
        out["methods"][name] = {}
        for eye, err in by_eye.items():
            ecc = raw["eccentricity"][:, {"left": 0, "right": 1}[eye]]
            rows = {}
            for s in range(1, err.shape[0]):
                e = err[s]
                per_bin = []
                for lo, hi in zip(bins[:-1], bins[1:]):
                    m = (ecc >= lo) & (ecc < hi)
                    per_bin.append(_stats(e[m]) | {"lo": lo, "hi": hi})
                rows[str(s)] = {"all": _stats(e), "within": _stats(e[ecc <= within]), "bins": per_bin}
            out["methods"][name][eye] = rows
    return out


def _stats(e: np.ndarray) -> dict:
    if len(e) == 0:
        return {"count": 0, "median": None, "p95": None}
    return {"count": int(len(e)), "median": float(np.median(e)), "p95": float(np.percentile(e, 95))}


def markdown(summary: dict) -> str:
    """The summary as Markdown: one table per method and eye (median / p95 degrees per bin)."""
    bins = summary["bins_deg"]
    lines = []
    for name, by_eye in summary["methods"].items():
        for eye, rows in by_eye.items():
            head = [f"{lo}–{hi}°" for lo, hi in zip(bins[:-1], bins[1:])] + [f"≤ {summary['within_deg']:g}°", "all"]
            lines += [f"**{name}, {eye} eye** — angular error, median / 95th percentile (degrees), "
                      f"by initial eccentricity", "", "| saccade | " + " | ".join(head) + " |",
                      "|---|" + "---|" * len(head)]
            for s, r in rows.items():
                cells = [_cell(b) for b in r["bins"]] + [_cell(r["within"]), _cell(r["all"])]
                lines.append(f"| {s} | " + " | ".join(cells) + " |")
            counts = [str(b["count"]) for b in rows["1"]["bins"]] + [str(rows["1"]["within"]["count"]),
                                                                    str(rows["1"]["all"]["count"])]
            lines += ["| targets | " + " | ".join(counts) + " |", ""]
    return "\n".join(lines)


def _cell(s: dict) -> str:
    return "—" if s["count"] == 0 else f"{s['median']:.2f} / {s['p95']:.2f}"


def plot(summary: dict):
    """Median error against initial eccentricity, per saccade (lines) and method (panels)."""
    import matplotlib.pyplot as plt

    methods = [(m, e) for m, by in summary["methods"].items() for e in by]
    fig, axes = plt.subplots(1, len(methods), figsize=(4 * len(methods), 3.4), sharey=True, squeeze=False)
    for ax, (m, e) in zip(axes[0], methods):
        for s, r in summary["methods"][m][e].items():
            b = [x for x in r["bins"] if x["count"]]
            ax.plot([(x["lo"] + x["hi"]) / 2 for x in b], [x["median"] for x in b], "o-", label=f"saccade {s}")
        ax.axhline(summary["bar_deg"], color="k", lw=0.8, ls="--", label=f"{summary['bar_deg']}° bar")
        ax.set(title=f"{m} ({e})", xlabel="initial eccentricity (°)", yscale="log")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("median angular error (°)")
    axes[0][-1].legend(fontsize=7)
    fig.tight_layout()
    return fig


def evaluate(models: dict, out_dir=None, n: int = DEFAULT_N, seed: int = DEFAULT_SEED,
             saccades: int = DEFAULT_SACCADES, batch: int = 256, spp: int | None = None,
             baselines: bool = True, training_targets: bool = False, int8: bool = False,
             progress: bool = True) -> dict:
    """Evaluate trained foveation networks and the baselines; optionally write JSON, Markdown, PNG.

    Parameters
    ----------
    models:
        ``{"left": module, "right": module}`` (one may be missing), as :func:`biolab.train.load_model`
        returns; their ``meta["dataset_attrs"]`` give the retina and scene.
    out_dir:
        Where ``foveation_eval.json``, ``.md`` and ``.png`` go (None: nothing written).
    n, seed, saccades, batch, spp:
        Targets, seed, saccades, views per render call, samples per photoreceptor (default: the
        training set's).
    baselines:
        Also run the centroid baselines.
    training_targets:
        Diagnostic: draw targets from the training set's ranges (training colours and sizes; new seeds,
        eccentricity still uniform) instead of the unseen ones, to separate generalisation from fit.
    int8:
        Also run the networks as the control loop's int8 fast path does ("network, int8"), on the
        same targets and render seeds, to measure what the quantisation costs.

    Returns
    -------
    dict
        The summary (:func:`summarise`).
    """
    from .baseline import CentroidBaseline, eye_frame_directions

    if not models:
        raise BiolabError("give at least one model (left and/or right)")
    attrs = [dict(m.meta["dataset_attrs"]) for m in models.values()]
    keys = ("layout", "layout_params", "seeds", "scene", "features")
    if any({k: a.get(k) for k in keys} != {k: attrs[0].get(k) for k in keys} for a in attrs):
        raise BiolabError("the two models were trained on different retinas or scenes; evaluate them apart")
    renderer = renderer_for(attrs[0], batch=batch, spp=spp)
    policies = {"network": {eye: network_policy(m) for eye, m in models.items()}}
    if int8:
        policies["network, int8"] = {eye: network_policy(m, int8=True) for eye, m in models.items()}
    if baselines:
        dirs = eye_frame_directions(renderer)
        e = {"left": 0, "right": 1}
        policies["centroid"] = {eye: CentroidBaseline(dirs[e[eye]]) for eye in models}
        policies["centroid, area-weighted"] = {eye: CentroidBaseline(dirs[e[eye]], area_weighted=True)
                                               for eye in models}
    ranges, exclude = None, EVAL_EXCLUDE_RADIUS_M
    if training_targets:
        from dataclasses import replace

        from ..data.targets import TargetRanges

        ranges = replace(TargetRanges.from_dict(attrs[0]["ranges"]), ecc_power=EVAL_ECC_POWER)
        exclude = None
    summary = summarise(closed_loop(renderer, policies, n=n, seed=seed, saccades=saccades, ranges=ranges,
                                    exclude_radius=exclude, progress=progress))
    summary["targets"] = "training ranges (diagnostic)" if training_targets else "unseen (EVAL_RANGES)"
    summary["spp"] = renderer.renderer.spp
    summary["models"] = {eye: {k: m.meta.get(k) for k in ("eye", "best", "epochs_run")} for eye, m in models.items()}
    if out_dir is not None:
        write(summary, out_dir)
    return summary


def write(summary: dict, out_dir) -> dict:
    """Write ``foveation_eval.json``, ``foveation_eval.md`` and ``foveation_eval.png`` into ``out_dir``."""
    from ..viz import save_png

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "foveation_eval.json").write_text(json.dumps(summary, indent=1))
    (out / "foveation_eval.md").write_text(markdown(summary))
    save_png(plot(summary), out / "foveation_eval.png")
    return {k: out / f"foveation_eval.{k}" for k in ("json", "md", "png")}
