"""The motor DNNs, one state at a time: the torch module against :class:`biolab.nets.single.NumpyNet`.

What is measured
----------------
The 10 motor DNNs that ship in ``models/motor/`` (voluntary and reflex of the neck and the four
limbs), each called on one input vector as the control loops call them (the cannon's neck and
limb at 100 Hz each): ``torch``, the trained :class:`~biolab.nets.ScaledNet` on a batch of one
under ``no_grad`` (float32 in, float64 out, what the policies did before); ``numpy``, the same
model as :class:`~biolab.nets.single.NumpyNet`. Both on one BLAS and one torch thread, as the
cannon loop runs them; interleaved call by call (:func:`common.alternating`), medians in µs per call,
and the largest difference of their outputs over the timed inputs.

Run: ``.venv/bin/python benchmarks/bench_motor_inference.py [--quick] [--json PATH]``.
"""

from __future__ import annotations

import statistics
import sys
import time

import common


def run(quick: bool = False) -> dict:
    import numpy as np
    import torch
    from threadpoolctl import threadpool_limits

    from biolab.cannon.models import shipped_motor_models
    from biolab.nets.single import NumpyNet
    from biolab.train import load_model

    torch.set_num_threads(1)
    rows = {}
    repeats = 30 if quick else 400
    with threadpool_limits(1, user_api="blas"):
        for complex_, paths in shipped_motor_models().items():
            for kind, path in zip(("voluntary", "reflex"), paths):
                model = load_model(path).eval()
                fast = NumpyNet(model)
                xs = np.random.default_rng(0).standard_normal((repeats, fast.in_features)) * \
                    model.in_scale.numpy() + model.in_mean.numpy()

                def slow(x, model=model):
                    with torch.no_grad():
                        return model(torch.from_numpy(x.astype(np.float32))[None])[0].double().numpy()

                variants = {"torch": slow, "numpy": fast}
                times = {k: [] for k in variants}
                diff = 0.0
                for f in variants.values():
                    f(xs[0])
                for i, order in enumerate(common.alternating(variants, repeats)):
                    out = {}
                    for k in order:
                        t0 = time.perf_counter()
                        out[k] = variants[k](xs[i])
                        times[k].append(1e6 * (time.perf_counter() - t0))
                    diff = max(diff, float(np.abs(out["torch"] - out["numpy"]).max()))
                us = {k: statistics.median(v) for k, v in times.items()}
                rows[f"{complex_} {kind}"] = dict(widths=repr(fast), us=us, ratio=us["torch"] / us["numpy"],
                                                  max_abs_diff=diff)
    total = {k: sum(r["us"][k] for r in rows.values()) for k in ("torch", "numpy")}
    return dict(models=rows, repeats=repeats, total_us=total, ratio=total["torch"] / total["numpy"])


def table(res: dict) -> str:
    lines = ["| model | layers | torch µs | numpy µs | torch / numpy | max abs diff |", "|---|---|---|---|---|---|"]
    for name, r in res["models"].items():
        lines.append(f"| {name} | {r['widths']} | {r['us']['torch']:.0f} | {r['us']['numpy']:.0f} | "
                     f"{r['ratio']:.2f} | {r['max_abs_diff']:.1e} |")
    t = res["total_us"]
    lines.append(f"| all 10 | | {t['torch']:.0f} | {t['numpy']:.0f} | **{res['ratio']:.2f}** | |")
    return "\n".join(lines)


def summary_rows(res: dict) -> list[str]:
    """Rows of ``run.py``'s summary table (benchmark | measured | bar | result)."""
    t = res["total_us"]
    return [f"| 10 motor DNNs, one state each: torch / numpy | {t['torch']:.0f} / {t['numpy']:.0f} µs "
            f"({res['ratio']:.2f}×) | (none) | - |"]


def heading(res: dict) -> str:
    """Heading of this benchmark's section in ``run.py``'s report (its table is :func:`table`)."""
    return "Motor DNN inference, one state at a time"


def main(argv=None) -> int:
    return common.main(argv, __doc__, lambda a: run(a.quick), table, quick_help="30 calls per model")


if __name__ == "__main__":
    sys.exit(main())
