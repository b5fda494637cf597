"""The cannon loop with all 20 of the paper's networks: simulated seconds per wall second, stage by stage.

What is measured
----------------
The loop of ``biolab run cannon`` with every network the paper's loop runs, as this lab runs
them, reproducible from a clean clone (no model outside the repository is needed):

- the **10 motor DNNs** that ship with the lab (``models/motor/``: a voluntary and a reflex DNN
  for the neck and each limb, :func:`biolab.cannon.shipped_motor_models`), in numpy
  (:class:`biolab.nets.single.NumpyNet`) as the main job runs them;
- the **10 vision DNNs** in their int8 stacks (:class:`biolab.cannon.Foveation`): the 2 foveation
  networks (the default recipe's shape: the red-ON front's 3,600 inputs, the paper's hidden
  layers) every frame before the tracking, and the 8 limb vision networks (3 outputs behind the
  luminance front) in their worker thread beside the frame's physics steps
  (``CannonLoop.limb_vision_lag``, the default); the familiar-size cue as with networks.

The vision networks are untrained (a network's cost does not depend on its weights; the trained
ones are made by the main job or trained outside it), so *perfect eyes steer*: every frame the
networks run and are paid for, their answers are dropped, and the oracle's take their place
(:class:`PaidOracle`: the exact eye rotations onto the ball, and each limb's exact end effector −
ball as its limb vision discrepancy, weighed by the tracker at :data:`LIMB_SCALE_M`). So the
limbs move as when trained eyes see, and each stage costs what it costs with 20 networks, except
that the tracker's fit converges faster on exact lines of sight than on the networks' (the
100-shot runs with the trained networks in ``docs/cannon.md`` measure that loop itself).

Each shot's stage timers (:data:`biolab.cannon.loop.STAGES`) are summed and divided by the
simulated time: wall seconds per simulated second, whose sum is the inverse of the real-time
factor. The bar of issue 5 is a real-time factor of at least 1.0 on 2 cores.

The tracker's fit (:meth:`biolab.cannon.BallTracker._robust_fit`, every vision frame): the fits the
shots made are recorded and solved again, from the same starts, by the tracker's own
Levenberg-Marquardt and by scipy's ``least_squares(loss="cauchy")`` (the fit it replaced) on the
same residuals, the two alternating round by round: ms per fit, their ratio, the distance between
their minima (position, and velocity over 0.5 s) and how much more the tracker's minimum costs
(relative; a fit of a few frames has a flat valley, where minima millimetres apart cost the same). Perfect eyes leave little to
fit (the warm start is the minimum), so the same fits are solved again with the networks' kind of
error on the lines of sight.

Run: ``.venv/bin/python benchmarks/bench_cannon.py [--quick] [--shots N] [--json PATH]``.
"""

from __future__ import annotations

import sys
import time

import common

SHOTS = 8
#: The limb vision estimates' expected error per axis (m) the tracker weighs the oracle's by: the
#: order of the trained networks' validation error (``docs/limb_vision.md``).
LIMB_SCALE_M = 0.1


class PaidOracle:
    """Perfect eyes that run, and pay for, the vision networks of ``networks`` every frame.

    :meth:`see` has :class:`biolab.cannon.Foveation`'s call: the networks compute (their limb
    vision stack deferred to its worker thread when the loop asks), their answers are dropped, and
    the oracle's are returned: :class:`biolab.cannon.OracleFoveation`'s eye rotations, and each
    limb's end effector − ball now (perfect limb vision).
    """

    def __init__(self, body, networks):
        from biolab.cannon import OracleFoveation

        self.body, self.networks, self.oracle = body, networks, OracleFoveation(body)
        self.int8, self.limb_vision = networks.int8, networks.limb_vision

    def see(self, onv, defer: bool = False):
        _, seen = self.networks.see(onv, defer=defer)
        d = self.body.data
        flying = self.body.cannon.in_flight()
        truth = {} if not flying else {
            c: d.site_xpos[self.body.group(c).end_effector_site] - d.xpos[flying[0].body]
            for c in self.limb_vision.complexes}
        return self.oracle(onv), (_Answer(seen, truth) if defer else truth)


class _Answer:
    """A deferred limb vision answer whose value is the oracle's (the worker's is waited for)."""

    def __init__(self, pending, truth: dict):
        self._pending, self._truth = pending, truth

    def result(self) -> dict:
        self._pending.result()
        return self._truth

    def close(self) -> None:
        self._pending.close()


def loop_with_20_networks(seed: int = 0):
    """The cannon loop with the shipped motor DNNs and 10 untrained vision DNNs of the loop's
    shapes, steered by :class:`PaidOracle` (module docstring)."""
    import torch

    from biolab.cannon import CannonLoop, FamiliarSize, Foveation
    from biolab.cannon.models import shipped_motor_models
    from biolab.eval import LimbVision
    from biolab.nets import ScaledNet, VisionDNN
    from biolab.train import load_model

    torch.manual_seed(seed)
    motor = {c: (load_model(v), load_model(r)) for c, (v, r) in shipped_motor_models().items()}
    loop = CannonLoop(None, None, seed=seed, neck=motor["neck"][0],
                      limbs=[v for c, (v, _) in motor.items() if c != "neck"],
                      reflexes=[r for _, r in motor.values()])
    # the default cannon networks' shape: the red-ON front (3,600 inputs) and the paper's layers
    left, right = (ScaledNet(VisionDNN(3600, 2, seed=k), torch.zeros(3600), torch.ones(3600), torch.zeros(2),
                             torch.ones(2), front="red_on", knee=2.0) for k in (0, 1))
    limbs = {}
    for k, (eye, c) in enumerate((e, c) for c in loop.workspaces for e in ("left", "right")):
        net = ScaledNet(VisionDNN(3600, 3, seed=2 + k), torch.zeros(3600), torch.ones(3600), torch.zeros(3),
                        torch.ones(3), front="luminance")
        net.meta = {"best": {"val_mse": LIMB_SCALE_M ** 2}}
        limbs[(eye, c)] = net
    vision = LimbVision(limbs)
    loop.foveation = PaidOracle(loop.body, Foveation(left, right, limb_vision=vision))
    loop.limb_scales = vision.rms_error()
    loop.ready()
    loop.size = FamiliarSize.calibrated(loop.body, loop.scene, loop.body.eyes(), loop.spp, loop._forward)
    return loop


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


def run(quick: bool = False, shots: int | None = None) -> dict:
    from biolab.cannon import BallTracker
    from biolab.cannon.loop import STAGES

    loop = loop_with_20_networks()
    shots = (1 if quick else SHOTS) if shots is None else shots
    problems, fit = [], BallTracker._robust_fit

    def recorded(tracker, x0, args):   # the tracker's fits, kept to be solved again below
        problems.append((tracker, x0.copy(), args))
        return fit(tracker, x0, args)

    BallTracker._robust_fit = recorded
    try:
        loop.shoot(0)                  # the kernels and the stacks' first products, untimed
        problems.clear()
        results = [loop.shoot(k) for k in range(1, shots + 1)]
    finally:
        BallTracker._robust_fit = fit
    sim = sum(r.sim_time for r in results)
    stages = {k: sum(r.stages[k] for r in results) / sim for k in STAGES}
    wall = sum(r.wall_time for r in results) / sim
    return {"shots": shots, "simulated_s": round(sim, 3), "networks": 20,
            "wall_s_per_simulated_s": {k: round(v, 4) for k, v in stages.items()},
            "wall_s_per_simulated_s_other": round(wall - sum(stages.values()), 4),
            "wall_s_per_simulated_s_total": round(wall, 3), "realtime": round(1.0 / wall, 3),
            "intercepted": sum(r.intercepted for r in results),
            "tracker_fit": _tracker_fits(problems, 1 if quick else 5),
            "load_avg": common.load_avg()}


def table(res: dict) -> str:
    rows = ["| stage | wall s per simulated s | share |", "|---|---|---|"]
    total = res["wall_s_per_simulated_s_total"]
    for name, v in [*res["wall_s_per_simulated_s"].items(), ("other (the loop's own)", res["wall_s_per_simulated_s_other"])]:
        rows.append(f"| {name} | {v:.3f} | {100 * v / total:.0f}% |")
    rows.append(f"| **loop, 20 DNNs** ({res['shots']} shots, {res['intercepted']} intercepted) | **{total:.3f}** | "
                f"real-time factor **{res['realtime']:.3f}** |")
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
    return "\n".join(rows)


def summary_rows(res: dict) -> list[str]:
    """Rows of ``run.py``'s summary table (benchmark | measured | bar | result)."""
    ok = "met" if res["realtime"] >= 1.0 else "not met"
    return [f"| cannon loop with 20 DNNs, simulated / wall time | {res['realtime']:.3f} | ≥ 1.0 | {ok} |"]


def heading(res: dict) -> str:
    """Heading of this benchmark's section in ``run.py``'s report (its table is :func:`table`)."""
    return "Cannon loop: wall time per simulated second, by stage"


def main(argv=None) -> int:
    return common.main(argv, __doc__, lambda a: run(a.quick, a.shots), table,
                       options=lambda ap: ap.add_argument("--shots", type=int, default=None,
                                                          help=f"shots timed after an untimed first (default {SHOTS})"))


if __name__ == "__main__":
    sys.exit(main())
