"""The main job's cannon loop, two ways of running it alternating shot by shot in one process.

What is measured
----------------
The loop of ``biolab run cannon``: the default foveation models (cached by the main job), the
motor DNNs that ship with the lab, and with ``--limb-vision MODEL`` (eight times: every limb and
eye) the limb vision DNNs, all 20 of the paper's networks. The same shots are fired by each
variant in turn, the order alternating, so that this host's drift (a third from one sitting to
the next) falls on both; reported: each variant's real-time factor (simulated over wall time),
its stages (wall s per simulated s), its interceptions, and the ratio to the baseline.

Pairs (``--pair``):

``threads``
    as shipped, Dr.Jit's pool shrunk to one worker but for the render (the bridge's pose sync,
    the vision networks' product; :data:`biolab.cannon.loop.LOOP_DRJIT_THREADS`), the product on
    two torch threads,
    against the full pool throughout with the product on one thread (the previous stop's);
``fit``
    the tracker's own robust fit (:meth:`biolab.cannon.BallTracker._robust_fit`) against scipy's
    ``least_squares(loss="cauchy")`` on the same residuals (the fit it replaced);
``rate``
    vision at :data:`RATE_HZ` (41.7 Hz: a frame every 12 physics steps) against the default
    50 Hz (:attr:`biolab.cannon.CannonLoop.vision_hz`): what the vision frames cost the loop;
``motor``
    the motor DNNs (neck and limb, voluntary and reflex) evaluated in numpy
    (:class:`biolab.nets.single.NumpyNet`, as shipped) against their torch modules on a batch of
    one (the previous stop's);
``render``
    both retinas' ``mi.render`` frozen (:attr:`biolab.render.RetinaRenderer.frozen`, as shipped)
    against traced afresh every frame (the previous stop's);
``lag``
    the limb vision networks run in a worker thread beside the frame's physics steps, their
    estimates reaching the tracker one frame later (``CannonLoop.limb_vision_lag``, as shipped),
    against run in the frame before the tracking (the previous stop's); needs ``--limb-vision``.

Without cached default models (a fresh clone before the main job) the foveation networks are
untrained ones of the default shape, said so in the result: a network's cost does not depend on
its weights, but such eyes never become sure of a flight, no limb is sent, and the motor stages
are idle. ``--quick``: one shot per variant.

Run: ``.venv/bin/python benchmarks/bench_cannon_variants.py [--pair threads|fit|rate|motor|render|lag] [--shots N]
[--limb-vision MODEL]... [--quick] [--json PATH]``.
"""

from __future__ import annotations

import sys

import common

PAIRS = ("threads", "fit", "rate", "motor", "render", "lag")
#: The lower vision rate of the ``rate`` pair (Hz, rounded to whole physics steps by the loop).
RATE_HZ = 40.0


def _foveation_models():
    """The cached default foveation models, or untrained ones of their shape (and which)."""
    import torch

    from biolab.cannon.models import cached_default_models
    from biolab.nets import ScaledNet, VisionDNN
    from biolab.train import load_model

    cached = cached_default_models()
    if cached is not None:
        return [load_model(p) for p in cached], True
    torch.manual_seed(0)
    return [ScaledNet(VisionDNN(3600, 2, seed=k), torch.zeros(3600), torch.ones(3600), torch.zeros(2),
                      torch.ones(2), front="red_on", knee=2.0) for k in (0, 1)], False


def _variants(pair: str, loop) -> dict:
    """``{name: apply()}``: each sets the loop up as that variant; the baseline second."""
    import biolab.cannon.loop as L
    from biolab.cannon import BallTracker
    from biolab.cannon.perception import STACK_THREADS

    if pair == "threads":
        import drjit as dr

        shipped = (L.LOOP_DRJIT_THREADS, STACK_THREADS)
        full = dr.thread_count()            # the process's pool: by default one worker per core

        def setting(pool, stack):
            def apply():
                L.LOOP_DRJIT_THREADS, loop.foveation.threads = pool, stack
            return apply

        return {"shipped": setting(*shipped), "full pool, 1 torch thread": setting(full, 1)}
    if pair == "rate":
        def rate(hz):
            def apply():
                loop.vision_hz = hz
            return apply

        slow, default = rate(RATE_HZ), rate(L.DEFAULTS["vision_hz"])
        slow()
        low = f"{loop.vision_hz:.1f} Hz"
        default()
        return {low: slow, f"{loop.vision_hz:.0f} Hz": default}
    if pair == "motor":
        from biolab.nets.single import NumpyNet, single_sample

        supports = NumpyNet.supports

        def motor(numpy: bool):
            def apply():
                # the neck's policy is made with each shot's HeadController, the limbs' once
                NumpyNet.supports = staticmethod(supports if numpy else (lambda model: False))
                for network in loop.limb_models.values():
                    p = network.policy
                    p._voluntary = single_sample(p.voluntary)
                    p._reflex = None if p.reflex is None else single_sample(p.reflex)
            return apply

        return {"numpy motor DNNs": motor(True), "torch motor DNNs": motor(False)}
    if pair == "render":
        def frozen(flag: bool):
            def apply():
                loop.scene.renderer(loop.body.eyes(**loop.eye_params), loop.spp).frozen = flag
            return apply

        return {"frozen render": frozen(True), "traced render": frozen(False)}
    if pair == "lag":
        if loop.foveation.limb_vision is None:
            raise SystemExit("bench_cannon_variants: --pair lag needs the limb vision networks (--limb-vision MODEL ...)")

        def lag(flag: bool):
            def apply():
                loop.limb_vision_lag = flag
            return apply

        return {"limb vision beside the physics": lag(True), "limb vision in the frame": lag(False)}
    own = BallTracker._robust_fit

    def solver(fit):
        def apply():
            BallTracker._robust_fit = fit
        return apply

    return {"own fit": solver(own), "scipy least_squares": solver(common.scipy_tracker_fit)}


def run(pair: str = "threads", shots: int = 10, limb_vision=(), quick: bool = False) -> dict:
    from biolab.cannon import BallTracker, CannonLoop
    from biolab.cannon.models import shipped_motor_models
    from biolab.eval import LimbVision
    from biolab.train import load_model

    if pair not in PAIRS:
        raise SystemExit(f"bench_cannon_variants: --pair {pair!r} is not one of {', '.join(PAIRS)}")
    shots = 1 if quick else shots
    (left, right), trained = _foveation_models()
    motor = shipped_motor_models()
    vision = LimbVision([load_model(p) for p in limb_vision]) if limb_vision else None
    loop = CannonLoop(left, right, seed=0, neck=load_model(motor["neck"][0]),
                      limbs=[load_model(v) for name, (v, _) in motor.items() if name != "neck"],
                      reflexes=[load_model(r) for _, r in motor.values()], limb_vision=vision)
    variants, fit = _variants(pair, loop), BallTracker._robust_fit
    results = {name: [] for name in variants}
    try:
        for k, order in enumerate(common.alternating(variants, shots)):
            for name in order:
                variants[name]()
                results[name].append(loop.shoot(k))
    finally:
        BallTracker._robust_fit = fit
        variants[next(iter(variants))]()
    out = {"pair": pair, "shots_each": shots, "trained_foveation": trained,
           "dnns": 12 + (len(vision.models) if vision else 0), "variants": {}}
    for name, rs in results.items():
        sim, wall = sum(r.sim_time for r in rs), sum(r.wall_time for r in rs)
        out["variants"][name] = {"real_time": round(sim / wall, 3), "intercepted": sum(r.intercepted for r in rs),
                                 "stages": {s: round(sum(r.stages[s] for r in rs) / sim, 3) for s in rs[0].stages}}
    first, base = (v["real_time"] for v in out["variants"].values())
    out["ratio"] = round(first / base, 3)
    out["load_avg"] = common.load_avg()
    return out


def table(res: dict) -> str:
    names = list(res["variants"])
    stages = list(res["variants"][names[0]]["stages"])
    rows = [f"{res['shots_each']} shots each, alternating; {res['dnns']} DNNs online"
            + ("" if res["trained_foveation"] else " (untrained foveation networks: no cached default models)"), "",
            "| variant | real-time factor | intercepted | " + " | ".join(stages) + " |",
            "|---|---|---|" + "---|" * len(stages)]
    for name in names:
        v = res["variants"][name]
        rows.append(f"| {name} | {v['real_time']:.3f} | {v['intercepted']} / {res['shots_each']} | "
                    + " | ".join(f"{v['stages'][s]:.3f}" for s in stages) + " |")
    rows.append("| " + " | ".join([f"**ratio** ({names[0]} / {names[1]})", f"**{res['ratio']:.3f}**"]
                                  + [""] * (1 + len(stages))) + " |")
    return "\n".join(rows)


def summary_rows(res: dict) -> list[str]:
    """Rows of ``run.py``'s summary table (benchmark | measured | bar | result)."""
    names = list(res["variants"])
    return [f"| cannon loop ({res['dnns']} DNNs), {names[0]} / {names[1]}, shot by shot | {res['ratio']:.3f} | "
            f"(a ratio, no bar) | — |"]


def heading(res: dict) -> str:
    """Heading of this benchmark's section in ``run.py``'s report (its table is :func:`table`)."""
    return f"Cannon loop variants: {res['pair']}"


def main(argv=None) -> int:
    def options(ap):
        ap.add_argument("--pair", default="threads", choices=PAIRS, help="which two variants (module docstring)")
        ap.add_argument("--shots", type=int, default=10, help="shots per variant")
        ap.add_argument("--limb-vision", metavar="MODEL", action="append", default=[],
                        help="a limb vision DNN (biolab train limb), once per limb and eye: all 20 DNNs")

    return common.main(argv, __doc__, lambda a: run(a.pair, a.shots, a.limb_vision, a.quick), table,
                       options=options)


if __name__ == "__main__":
    sys.exit(main())
