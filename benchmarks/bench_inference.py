"""Latency of the virtual human's 10 vision DNNs for one control step, and the memory-bound floor.

What is measured
----------------
One control step evaluates 2 foveation DNNs (10,800 → 1000-500-250-100-50-25 → 2) and 8 limb
vision DNNs (→ 3), 114.6M weights in all, each on its eye's ONV (batch 1 per network). Variants,
interleaved in one process, medians over repeated calls:

- ``loop``: the 10 trained-model modules (:class:`biolab.nets.ScaledNet`) called one after another;
- ``stack``: :class:`biolab.nets.VisionStack`, one ``baddbmm`` per layer for all 10 networks;
- ``stack bf16``: the same with bfloat16 weights (half the bytes);
- ``int8``: :class:`biolab.nets.QuantizedVisionStack`, the first layers in int8 (a quarter of the
  bytes), the five networks of an eye in one product on their shared raw ONV; its largest
  deviation from the float32 stack is reported in units of the outputs' spread;
- ``floor``: reading the stacked float32 weights once (``torch.sum`` over them): at batch 1 every
  weight is used once per step, so no evaluation can beat the time memory takes to deliver them;
- ``int8 fronts``: the 10 networks with the cannon loop's fronts, one
  :class:`biolab.nets.QuantizedVisionStack` of networks that read one value per photoreceptor
  (3,600 inputs): the 2 foveation networks behind the red-ON front, the 8 limb vision networks
  behind :data:`LIMB_FRONT`; the raw ONVs in, each eye's fronts computed once (the loop itself
  now runs the 8 in a stack of their own beside its physics steps,
  :class:`biolab.cannon.perception.DeferredLimbs`).

The bar is 5 ms per step on 2 cores. ``--threads`` sets torch's thread count (default: torch's).

Run: ``.venv/bin/python benchmarks/bench_inference.py [--quick] [--json PATH]``.
"""

from __future__ import annotations

import statistics
import sys
import time

import common

BAR_MS = 5.0
#: The limb vision networks' front in the cannon's configuration (docs/limb_vision.md).
LIMB_FRONT = "luminance"


def _models(in_features: int, hidden, fronts=("raw",) * 10):
    import torch

    from biolab.nets import ScaledNet, VisionDNN

    from biolab.nets.fronts import make_front

    # Scaled as training scales them for the benchmark's U(0, 1) inputs (behind their front), so
    # the first layer sees standardised values, as it does in a trained model.
    sample = torch.rand(512, in_features, generator=torch.Generator().manual_seed(0))
    models = []
    for i, front in enumerate(fronts):
        out = 2 if i < 2 else 3
        x = make_front(front)(sample)
        net = VisionDNN(x.shape[1], out, hidden=hidden, seed=i)
        models.append(ScaledNet(net, x.mean(0), torch.full((x.shape[1],), float(x.std())),
                                torch.zeros(out), torch.ones(out), front=front).eval())
    return models


def run(quick: bool = False, threads: int | None = None) -> dict:
    import torch

    from biolab.nets import PAPER_HIDDEN, QuantizedVisionStack, VisionStack

    if threads:
        torch.set_num_threads(threads)
    in_features, hidden = (1080, [h // 10 for h in PAPER_HIDDEN]) if quick else (10_800, list(PAPER_HIDDEN))
    models = _models(in_features, hidden)
    stack, stack16 = VisionStack(models), VisionStack(models, dtype=torch.bfloat16)
    which = torch.tensor([0, 1, 0, 0, 0, 0, 1, 1, 1, 1])  # each network's eye
    quantized = QuantizedVisionStack(models, which.tolist())
    cannon_models = _models(in_features, hidden, ("red_on",) * 2 + (LIMB_FRONT,) * 8)
    cannon = QuantizedVisionStack(cannon_models, which.tolist())
    eyes = torch.rand(2, 1, in_features)                  # the two ONVs of this step
    onvs = eyes[which]

    def loop():
        with torch.no_grad():
            return [m(onvs[i]) for i, m in enumerate(models)]

    weights = list(stack.weights)
    variants = {"loop": loop, "stack": lambda: stack(onvs), "stack bf16": lambda: stack16(onvs),
                "int8": lambda: quantized(eyes), "floor": lambda: [w.sum() for w in weights],
                "int8 fronts": lambda: cannon(eyes)}
    # Same results: the stack is a faithful batched evaluation of the 10 networks.
    ref, got = loop(), stack(onvs)
    max_diff = max(float((a - b).abs().max()) for a, b in zip(ref, got))
    # The int8 stack's error, on 256 inputs, in units of each output's spread over them.
    many = torch.rand(2, 256, in_features)
    exact, approx = stack(many[which]), quantized(many)
    int8_err = max(float(((a - b).abs() / a.std(0)).max()) for a, b in zip(exact, approx))
    with torch.no_grad():
        exact = [m(many[i]) for m, i in zip(cannon_models, which.tolist())]
    fronts_err = max(float(((a - b).abs() / a.std(0)).max()) for a, b in zip(exact, cannon(many)))
    times = {k: [] for k in variants}
    for f in variants.values():
        f()
    repeats = 5 if quick else 60
    for _ in range(repeats):
        for k, f in variants.items():
            t0 = time.perf_counter()
            f()
            times[k].append(1e3 * (time.perf_counter() - t0))
    ms = {k: statistics.median(v) for k, v in times.items()}
    best = min(ms["stack"], ms["stack bf16"], ms["loop"], ms["int8"])
    nbytes = sum(w.numel() * 4 for w in weights)
    return dict(networks=10, in_features=in_features, hidden=hidden, threads=torch.get_num_threads(),
                weights=sum(w.numel() for w in weights), weight_mb=nbytes / 2**20,
                ms=ms, min_ms={k: min(v) for k, v in times.items()}, repeats=repeats,
                bandwidth_gb_s=nbytes / ms["floor"] / 1e6, stack_vs_loop_max_abs_diff=max_diff,
                int8_max_err_spread=int8_err, fronts_max_err_spread=fronts_err, limb_front=LIMB_FRONT,
                best_ms=best, bar_ms=BAR_MS, **{"pass": best <= BAR_MS},
                fronts_ms=ms["int8 fronts"], fronts_pass=ms["int8 fronts"] <= BAR_MS)


def table(res: dict) -> str:
    rows = ["| variant | ms per step (median) | fastest | × bar |", "|---|---|---|---|"]
    for k, v in res["ms"].items():
        rows.append(f"| {k} | {v:.2f} | {res['min_ms'][k]:.2f} | {v / res['bar_ms']:.1f} |")
    return "\n".join(rows) + (f"\n\n{res['weights'] / 1e6:.1f}M weights ({res['weight_mb']:.0f} MiB float32), "
                              f"{res['threads']} threads; memory delivers {res['bandwidth_gb_s']:.1f} GB/s, so "
                              f"float32 weights alone take {res['ms']['floor']:.1f} ms per step; "
                              f"stack = loop within {res['stack_vs_loop_max_abs_diff']:.1e}; int8 = stack within "
                              f"{res['int8_max_err_spread']:.3f} of each output's spread; int8 fronts (red-ON "
                              f"foveation, {res['limb_front']} limb vision) = their float networks within "
                              f"{res['fronts_max_err_spread']:.3f}.")


def summary_rows(res: dict) -> list[str]:
    """Rows of ``run.py``'s summary table (benchmark | measured | bar | result)."""
    return [f"| 10 vision DNNs, one control step, batched, the paper's raw ONV (best variant) | {res['best_ms']:.1f} ms "
            f"(weights alone {res['ms']['floor']:.1f} ms) | <= {res['bar_ms']} ms | "
            f"{common.verdict(res['pass'])} |",
            f"| 10 vision DNNs, one control step, with the cannon's fronts (int8, 3,600 inputs, one stack) | "
            f"{res['fronts_ms']:.1f} ms | <= {res['bar_ms']} ms | {common.verdict(res['fronts_pass'])} |"]


def heading(res: dict) -> str:
    """Heading of this benchmark's section in ``run.py``'s report (its table is :func:`table`)."""
    return "Vision DNN inference, one control step"


def main(argv=None) -> int:
    return common.main(argv, __doc__, lambda a: run(a.quick, a.threads), table,
                       quick_help="a smoke run on networks a tenth as wide",
                       options=lambda ap: ap.add_argument("--threads", type=int,
                                                          help="torch threads (default: torch's choice)"))


if __name__ == "__main__":
    sys.exit(main())
