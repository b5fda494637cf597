"""The cannon loop's speed: simulated seconds per wall second, stage by stage.

What is measured
----------------
A :class:`biolab.cannon.CannonLoop` with the paper's retinas (3,600 photoreceptors per eye),
steered by perfect eyes so that its limbs move as when the eyes see, fires ``SHOTS`` shots at
its defaults (50 Hz vision, spp 1, int8 networks, the limb's
teacher every 5 steps, the neck's controller every 5 steps). Each shot's stage timers
(:data:`biolab.cannon.loop.STAGES`) are summed and divided by the simulated time: wall seconds
per simulated second, whose sum is the inverse of the real-time factor. The "vision_dnns"
stage is the measured cost of the two foveation networks of the default recipe's shape (the
red-ON front's 3,600 inputs, the paper's hidden layers; untrained: a network's cost does not
depend on its weights) in the loop's int8 stack, at the vision rate, in place of the oracle's. The bar of issue 5 is a
real-time factor of at least 1.0 on 2 cores.

The loop runs 2 of the paper's 20 networks. Beside it, the same process times what the other 18
would cost per simulated second at the loop's rates: the 8 limb vision networks (3 outputs, the
paper's hidden layers, behind the luminance front: 3,600 inputs) in the foveation networks' int8
stack, as the loop runs them with ``limb_vision`` (their cost is that stack's time less the two
foveation networks' alone; the stack on ``STACK_THREADS`` torch threads, Dr.Jit's pool shrunk as
the loop shrinks it), and 10 motor networks (a voluntary 6×300 and a reflex 4×100 per complex,
the left arm's input sizes) per motor step, on one torch thread as the loop runs its own;
``projected`` adds them to the loop's stages.

With ``--limb MODEL`` (once per limb; trained limb voluntary DNNs, ``biolab train motor
--voluntary-objective``) the same shots are also fired by a second loop whose limbs those
networks drive, the two loops alternating shot by shot in either order on the same body, and the
table adds both loops' real-time factors, their ratio and their interceptions.

The tracker's fit (:meth:`biolab.cannon.BallTracker._robust_fit`, every vision frame): the fits the
shots made are recorded and solved again, from the same starts, by the tracker's own
Levenberg-Marquardt and by scipy's ``least_squares(loss="cauchy")`` (the fit it replaced) on the
same residuals, the two alternating round by round: ms per fit, their ratio, the distance between
their minima (position, and velocity over 0.5 s) and how much more the tracker's minimum costs
(relative; a fit of a few frames has a flat valley, where minima millimetres apart cost the same). Perfect eyes leave little to
fit (the warm start is the minimum), so the same fits are solved again with the networks' kind of
error on the lines of sight.

Run: ``.venv/bin/python benchmarks/bench_cannon.py [--quick] [--limb MODEL]... [--json PATH]``.
"""

from __future__ import annotations

import sys
import time

import common

SHOTS = 4


def _per_call(fn, calls: int) -> float:
    fn()
    start = time.perf_counter()
    for _ in range(calls):
        fn()
    return (time.perf_counter() - start) / calls


def _side_by_side(loop, limbs, shots: int) -> dict:
    """The teacher's limbs against ``limbs``' voluntary DNNs, shot by shot in alternating order."""
    from biolab.cannon import CannonLoop
    from biolab.train import load_model

    nets = CannonLoop(None, None, seed=0, body=loop.body, limbs=[load_model(p) for p in limbs])
    loops, done = {"teacher": loop, "networks": nets}, {"teacher": [], "networks": []}
    for k, order in enumerate(common.alternating(loops, shots)):
        for name in order:
            done[name].append(loops[name].shoot(k))
    rt = {name: sum(r.sim_time for r in rs) / sum(r.wall_time for r in rs) for name, rs in done.items()}
    return {"limbs": sorted(nets.limb_models), "shots": shots,
            "realtime": {k: round(v, 3) for k, v in rt.items()}, "ratio": round(rt["networks"] / rt["teacher"], 3),
            "intercepted": {name: sum(r.intercepted for r in rs) for name, rs in done.items()},
            "effort": {name: round(sum(r.effort for r in rs) / len(rs), 4) for name, rs in done.items()}}


def _noisy(problems, seed: int = 0) -> list:
    """The recorded fits with the foveation networks' kind of error on every line of sight: 0.5°
    (the magnitude of a normal draw) in a random direction, and 15% of the frames 20° off (a
    network that lost the ball). Perfect eyes put the warm start at the minimum already."""
    import numpy as np

    rng = np.random.default_rng(seed)
    out = []
    for tracker, x0, (dt, o, u, *rest) in problems:
        k = rng.normal(size=u.shape)
        k -= (k * u).sum(-1, keepdims=True) * u
        k /= np.linalg.norm(k, axis=-1, keepdims=True)
        angle = np.radians(np.where(rng.random(u.shape[:-1]) < 0.15, 20.0, 0.5 * np.abs(rng.normal(size=u.shape[:-1]))))
        out.append((tracker, x0, (dt, o, np.cos(angle)[..., None] * u + np.sin(angle)[..., None] * k, *rest)))
    return out


def _tracker_fits(problems, rounds: int) -> dict:
    """The recorded ``problems`` (tracker, start, residual arguments), as the perfect eyes made
    them and with the networks' kind of error (:func:`_noisy`), solved by the tracker's own fit
    and by scipy's, alternating round by round (module docstring)."""
    import numpy as np

    from biolab.cannon.perception import cauchy_cost

    def own(tracker, x0, args):
        return tracker._robust_fit(x0, args)[0]

    def scipy(tracker, x0, args):
        return common.scipy_tracker_fit(tracker, x0, args)[0]

    def cost(problem, x):
        tracker, _, args = problem
        return cauchy_cost(tracker._model(x, *args)[0])

    solvers = {"own": own, "scipy": scipy}
    out = {"fits": len(problems), "rounds": rounds}
    for eyes, batch in (("perfect eyes", problems), ("noisy eyes", _noisy(problems))):
        seconds, found = {k: 0.0 for k in solvers}, {}
        for order in common.alternating(solvers, rounds):
            for name in order:
                start = time.perf_counter()
                found[name] = [solvers[name](*p) for p in batch]
                seconds[name] += time.perf_counter() - start
        gaps = [max(np.abs(a[:3] - b[:3]).max(), 0.5 * np.abs(a[3:] - b[3:]).max())
                for a, b in zip(found["own"], found["scipy"])]
        # a few-frame fit's valley is flat: minima mm apart can cost the same
        excess = max((cost(p, a) - cost(p, b)) / cost(p, b) for p, a, b in zip(batch, found["own"], found["scipy"]))
        ms = {k: 1e3 * v / (rounds * len(batch)) for k, v in seconds.items()}
        out[eyes] = {"ms_per_fit": {k: round(v, 3) for k, v in ms.items()},
                     "scipy_over_own": round(ms["scipy"] / ms["own"], 2),
                     "median_gap_mm": round(1e3 * float(np.median(gaps)), 4),
                     "largest_gap_mm": round(1e3 * float(max(gaps)), 3),
                     "largest_cost_excess": float(f"{excess:.2g}")}
    return out


def run(quick: bool = False, limbs=()) -> dict:
    import torch

    from biolab.backend import drjit_threads
    from biolab.cannon import BallTracker, CannonLoop
    from biolab.cannon.loop import STAGES, VISION_DRJIT_THREADS
    from biolab.cannon.perception import STACK_THREADS
    from biolab.control import MotorFeatures
    from biolab.nets import QuantizedVisionStack, ScaledNet, VisionDNN
    from biolab.nets.motor import reflex_dnn, voluntary_dnn

    torch.manual_seed(0)
    # the default cannon networks' shape: the red-ON front (3,600 inputs) and the paper's layers
    left, right = (ScaledNet(VisionDNN(3600, 2, seed=k), torch.zeros(3600), torch.ones(3600), torch.zeros(2),
                             torch.ones(2), front="red_on", knee=2.0) for k in (0, 1))
    # Perfect eyes drive the loop so that the limb is sent and the teacher runs as it does when
    # the eyes see (untrained networks never become sure of a flight, and no limb would move);
    # the networks' own cost per frame, timed below, takes the place of the oracle's.
    loop = CannonLoop(None, None, seed=0)
    shots = 1 if quick else SHOTS
    problems, fit = [], BallTracker._robust_fit

    def recorded(tracker, x0, args):   # the tracker's fits, kept to be solved again below
        problems.append((tracker, x0.copy(), args))
        return fit(tracker, x0, args)

    BallTracker._robust_fit = recorded
    try:
        results = [loop.shoot(k) for k in range(shots)]
    finally:
        BallTracker._robust_fit = fit
    sim = sum(r.sim_time for r in results)
    stages = {k: sum(r.stages[k] for r in results) / sim for k in STAGES}

    # what the 18 networks the loop does not run by default would add; the limb vision networks
    # as the loop runs them (biolab.cannon.Foveation's limb_vision): in the foveation networks' stack
    limbs8 = [ScaledNet(VisionDNN(3600, 3, seed=k), torch.zeros(3600), torch.ones(3600), torch.zeros(3),
                        torch.ones(3), front="luminance") for k in range(2, 10)]
    ten = QuantizedVisionStack([left, right, *limbs8], [0, 1] + [0, 1] * 4)
    two = QuantizedVisionStack([left, right], [0, 1])
    x = torch.rand(2, 1, 10800)
    calls = 5 if quick else 40
    threads = torch.get_num_threads()
    with torch.no_grad():
        # the vision networks as the loop runs them (biolab.cannon.Foveation, CannonLoop)
        torch.set_num_threads(STACK_THREADS)
        with drjit_threads(VISION_DRJIT_THREADS):
            t2, t10 = _per_call(lambda: two(x), calls), _per_call(lambda: ten(x), calls)
        t8 = t10 - t2
        torch.set_num_threads(1)       # and the motor networks, on the loop's one thread between frames
        arm = MotorFeatures.of(loop.body, "left_arm")
        motor = [(voluntary_dnn(arm.voluntary_inputs, arm.muscles), torch.rand(1, arm.voluntary_inputs))
                 for _ in range(5)] + [(reflex_dnn(arm.muscles), torch.rand(1, arm.reflex_size)) for _ in range(5)]
        tm = _per_call(lambda: [net(v) for net, v in motor], calls)
    torch.set_num_threads(threads)
    vision_hz, motor_hz = loop.vision_hz, 1.0 / (loop.motor_steps * loop.body.model.opt.timestep)
    oracle = stages["vision_dnns"]
    stages["vision_dnns"] = t2 * vision_hz
    wall = sum(r.wall_time for r in results) / sim - oracle + stages["vision_dnns"]
    extra = {"limb_vision_dnns": t8 * vision_hz, "motor_dnns": tm * motor_hz}
    projected = wall + sum(extra.values())
    return {"shots": shots, "simulated_s": round(sim, 3),
            "wall_s_per_simulated_s": {k: round(v, 4) for k, v in stages.items()},
            "wall_s_per_simulated_s_total": round(wall, 3), "realtime": round(1.0 / wall, 3),
            "extra_wall_s_per_simulated_s": {k: round(v, 4) for k, v in extra.items()},
            "ms_per_frame": {"2 vision dnns": round(1e3 * t2, 2), "10 vision dnns": round(1e3 * t10, 2),
                             "10 motor dnns": round(1e3 * tm, 2)},
            "projected_realtime_20_dnns": round(1.0 / projected, 3),
            "intercepted": sum(r.intercepted for r in results),
            "tracker_fit": _tracker_fits(problems, 1 if quick else 5),
            **({"limb_dnns": _side_by_side(loop, limbs, 2 if quick else 2 * SHOTS)} if limbs else {}),
            "load_avg": common.load_avg()}


def table(res: dict) -> str:
    rows = ["| stage | wall s per simulated s | share |", "|---|---|---|"]
    total = res["wall_s_per_simulated_s_total"]
    for name, v in res["wall_s_per_simulated_s"].items():
        rows.append(f"| {name} | {v:.3f} | {100 * v / total:.0f}% |")
    rows.append(f"| **loop (2 DNNs)** | **{total:.3f}** | real-time factor **{res['realtime']:.3f}** |")
    for name, v in res["extra_wall_s_per_simulated_s"].items():
        rows.append(f"| + {name} (not in the default loop) | {v:.3f} | |")
    rows.append(f"| **projected, 20 DNNs** | | real-time factor **{res['projected_realtime_20_dnns']:.3f}** |")
    fits = res["tracker_fit"]
    rows += ["", f"The tracker's fit, the {fits['fits']} fits of these shots solved again {fits['rounds']}x, "
                 "alternating (ms per fit):", "",
             "| lines of sight | own | scipy | ratio (scipy / own) | minima apart: median, largest | own cost above scipy's, largest |",
             "|---|---|---|---|---|---|"]
    for eyes in ("perfect eyes", "noisy eyes"):
        f = fits[eyes]
        rows.append(f"| {eyes} | {f['ms_per_fit']['own']:.3f} | {f['ms_per_fit']['scipy']:.3f} | "
                    f"**{f['scipy_over_own']:.2f}** | {f['median_gap_mm']:.4f}, {f['largest_gap_mm']:.3f} mm | "
                    f"{f['largest_cost_excess']:.2g} |")
    side = res.get("limb_dnns")
    if side:
        rows += ["", f"Side by side, {side['shots']} shots each, alternating: the limbs' teachers against "
                     f"voluntary DNNs for {', '.join(side['limbs'])}", "",
                 "| limbs | real-time factor | intercepted | effort |", "|---|---|---|---|"]
        rows += [f"| {name} | {side['realtime'][name]:.3f} | {side['intercepted'][name]} / {side['shots']} | "
                 f"{side['effort'][name]:.4f} |" for name in ("teacher", "networks")]
        rows.append(f"| **ratio** (networks / teacher) | **{side['ratio']:.3f}** | | |")
    return "\n".join(rows)


def summary_rows(res: dict) -> list[str]:
    """Rows of ``run.py``'s summary table (benchmark | measured | bar | result)."""
    ok = "met" if res["realtime"] >= 1.0 else "not met"
    return [f"| cannon loop, simulated / wall time (2 of 20 DNNs; 20 projected: "
            f"{res['projected_realtime_20_dnns']:.3f}) | {res['realtime']:.3f} | ≥ 1.0 | {ok} |"]


def heading(res: dict) -> str:
    """Heading of this benchmark's section in ``run.py``'s report (its table is :func:`table`)."""
    return "Cannon loop: wall time per simulated second, by stage"


def main(argv=None) -> int:
    return common.main(argv, __doc__, lambda a: run(a.quick, a.limb or ()), table,
                       options=lambda ap: ap.add_argument("--limb", metavar="MODEL", action="append",
                                                          help="a limb voluntary DNN: also run the loop with it"))


if __name__ == "__main__":
    sys.exit(main())
