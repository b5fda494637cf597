"""Closed-loop evaluation of a complex's motor DNNs against their teacher, on unseen targets.

Each trial draws a start posture and a reachable target (:func:`~biolab.control.draw_reach`)
from a stream no training set uses (``default_rng([EVAL_STREAM, seed])``; training chunks come
from ``default_rng([seed, k])``), then runs, from the same initial state, the DNN controller
(:class:`~biolab.control.NetworkPolicy` in a :class:`~biolab.control.MotorController`), the
teacher (:class:`~biolab.control.TeacherPolicy`, the same step pattern) and the teacher's desired
activations executed as the DNNs' are (:class:`~biolab.control.DesiredPolicy`: what DNNs that
imitated their labels exactly would do) and, when given, the coordination DNN in place of the
teacher's static optimisation (:class:`~biolab.control.CoordinationPolicy`), each for ``settle``
seconds in gravity with muscle dynamics. Reported per policy (a
:class:`~biolab.control.ReachReport`): the distance to the target ``settle`` seconds after the
start (median, 95th percentile), the share within the issue's bar, the arrival time (from which
the error stays below the bar) and the effort (mean activation of the complex's muscles).

With a reflex DNN the voluntary DNN also runs alone (``"voluntary"``) on the same trials, so the
table shows what the reflex adds. With ``push`` every trial's end effector gets the training
data's kind of disturbance, a force pulse of ``push`` newtons for
:data:`~biolab.data.motor.PUSH_S` seconds, :data:`PUSH_AFTER_S` after the plan has ended (its
direction drawn per trial from a stream of its own, so the targets stay those without the push):
the reflex's job is the return from such a stretch, and the largest error from the pulse on is
reported beside the final one.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..errors import BiolabError, check_range
from ..train.config import COORDINATION_DEFAULTS, recorded_options

#: The issue's bars on the median final error (m): the hand 2 cm, the foot 3 cm.
BARS = {"left_arm": 0.02, "right_arm": 0.02, "left_leg": 0.03, "right_leg": 0.03}
#: First entropy word of the evaluation's target stream (training uses ``[seed, chunk]``).
EVAL_STREAM = 7919
#: Seconds after the plan's end at which ``push``'s pulse starts (the hold has settled a little).
PUSH_AFTER_S = 0.05
DEFAULT_N = 20
DEFAULT_SEED = 0


def _run(body, controller, target, steps: int, bar: float, report, teacher_policy=None, push=None) -> float:
    """One trial into ``report``; returns the seconds its control steps took. ``push``: ``(force (3,),
    first step, last step)`` of a pulse on the end effector's body, or None."""
    import time

    m, d = body.model, body.data
    f = controller.features
    controller.reset(d, target)
    start = d.site_xpos[f.site].copy()
    errors, effort, residuals = np.empty(steps), np.empty(steps), []
    pushed = m.site_bodyid[f.site]
    seconds = 0.0
    for k in range(steps):
        if push is not None:
            d.xfrc_applied[pushed, :3] = push[0] if push[1] <= k < push[2] else 0.0
        t0 = time.perf_counter()
        controller.step(d)
        seconds += time.perf_counter() - t0
        errors[k] = np.linalg.norm(target - d.site_xpos[f.site])
        effort[k] = d.act[f.actadr].mean()
        if teacher_policy is not None:
            residuals.append(teacher_policy.last.solution.relative_residual)
    above = np.flatnonzero(errors > bar)
    arrival = 0.0 if not above.size else (np.inf if above[-1] == steps - 1 else (above[-1] + 1) * m.opt.timestep)
    report.distance.append(float(np.linalg.norm(target - start)))
    report.final_error.append(float(errors[-1]))
    report.effort.append(float(effort.mean()))
    report.arrival.append(float(arrival))
    if push is not None:
        report.after_push.append(float(errors[push[1]:].max()))
        d.xfrc_applied[pushed, :3] = 0.0
    if residuals:
        report.residual_median.append(float(np.median(residuals)))
        report.residual_p95.append(float(np.percentile(residuals, 95)))
    return seconds


def evaluate_motor(voluntary, reflex=None, complex: str | None = None, n: int = DEFAULT_N,
                   seed: int = DEFAULT_SEED, teacher: bool = True, body=None, settle: float | None = None,
                   progress: bool = True, training_targets: bool = False, coordination=None,
                   coordination_omega: float | None = None, hold_s: float | None = None, push: float = 0.0) -> dict:
    """Reach ``n`` unseen targets with the DNNs and (``teacher``) with the teacher.

    Parameters
    ----------
    voluntary, reflex
        Loaded models (:func:`biolab.train.load_model`) of one complex; ``reflex`` optional,
        ``voluntary`` too when a ``coordination`` model is given.
    complex
        The complex; default the one the models were trained on (it must match).
    n, seed
        Trials and the seed of the evaluation's target stream.
    teacher
        Also run the teacher, and its desired activations as a policy (``"labels"``), on the same
        starts and targets.
    body
        A :func:`~biolab.body.build_body` body to reuse.
    settle
        Seconds per trial (default the training set's).
    training_targets
        Diagnostic: replay the first trial of each of the training set's first ``n`` chunks
        (their start and target come from ``default_rng([data seed, k])`` first), reaches the
        DNNs were trained on (or validated on, when the split put them there).
    coordination
        A loaded coordination model of the same complex (:mod:`biolab.train.motor`), run as a
        policy of its own (``"coordination"``).
    coordination_omega
        The bandwidth of the task law whose demand the coordination DNN meets (rad/s; default
        :data:`~biolab.control.policy.COORDINATION_OMEGA`; the teacher and its labels keep the
        teacher's own, with which the data were made).
    hold_s
        The neck only: seconds each gaze is held after the turn (:func:`evaluate_head`, which
        evaluates the neck's DNNs on head turns in place of this function's reaches).
    push
        Newtons of a force pulse on the end effector's body in every trial's hold (module
        docstring); 0: none. The limbs only.

    Returns
    -------
    dict
        ``{"complex", "n", "seed", "bar_m", "push_n", "network": summary, "voluntary": summary,
        "coordination": summary, "labels": summary, "teacher": summary, "trials": per-trial lists}``
        (summaries of :class:`~biolab.control.ReachReport`; each policy's only when run).
    """
    import mujoco
    import torch
    from threadpoolctl import threadpool_limits
    from tqdm.auto import tqdm

    from ..body import build_body
    from ..control import (CoordinationPolicy, DesiredPolicy, MotorController, MotorFeatures, NetworkPolicy,
                           ReachReport, TeacherPolicy, draw_reach, motor_teacher)
    from ..control.policy import COORDINATION_OMEGA, check_motor_model
    from ..data.motor import PUSH_S
    from ..train.model_file import trained_for

    if voluntary is None and coordination is None:
        raise BiolabError("no motor model given; give a voluntary or a coordination model")
    trained = trained_for(voluntary if voluntary is not None else coordination)[1]
    if trained == "neck":
        if push:
            raise BiolabError("a push applies to the limbs' reaches; the neck's turns are evaluated without one")
        if complex not in (None, "neck") or training_targets:
            raise BiolabError("the neck's models turn the head: evaluate them with --complex neck on unseen gaze directions")
        return evaluate_head(voluntary, reflex, coordination, n=n, seed=seed, teacher=teacher, body=body,
                             progress=progress, coordination_omega=coordination_omega, hold_s=hold_s)
    if hold_s is not None:
        raise BiolabError("a hold time applies to the neck's head turns; a reach's length is its training set's settle time")
    if voluntary is not None and trained_for(voluntary)[0] != "voluntary":
        raise BiolabError("the first model is not a voluntary motor DNN; give the model.pt of "
                          "`biolab train motor` OUT/voluntary (or the run folder OUT)")
    if trained is None:
        raise BiolabError("the models are not motor DNNs; give the model.pt files of `biolab train motor`")
    if reflex is not None and (voluntary is None or trained_for(reflex) != ("reflex", trained)):
        raise BiolabError(f"the reflex model is not the {trained} reflex DNN trained with this voluntary one")
    if coordination is not None and trained_for(coordination) != ("coordination", trained):
        raise BiolabError(f"the coordination model is not a {trained} coordination DNN "
                          "(the model.pt of `biolab train motor --coordination` OUT/coordination)")
    complex = complex or trained
    if complex != trained:
        raise BiolabError(f"the models drive the {trained}, not the {complex}; pass --complex {trained}")
    n = check_range("eval motor", "n", n, 1, 100_000, integer=True)
    push = check_range("eval motor", "push", push, 0, 1000)
    body = body or build_body()
    m, d = body.model, body.data
    features = MotorFeatures.of(body, complex)
    for model, kind in ((voluntary, "voluntary"), (reflex, "reflex"), (coordination, "coordination")):
        if model is not None:
            check_motor_model(model, features, complex, kind, who=f"the {kind} model")
    attrs = (voluntary if voluntary is not None else coordination).meta["dataset_attrs"]
    duration = float(attrs.get("duration_s"))
    settle = float(attrs.get("settle_s") if settle is None else settle)
    steps = int(round(settle / m.opt.timestep))
    bar = BARS[complex]
    policies = {}
    if voluntary is not None:
        policies["network"] = NetworkPolicy(voluntary, reflex)
        if reflex is not None:
            policies["voluntary"] = NetworkPolicy(voluntary)
    if coordination is not None:
        omega = COORDINATION_OMEGA if coordination_omega is None else coordination_omega
        policies["coordination"] = CoordinationPolicy(coordination, motor_teacher(body, complex), omega)
    tpol = TeacherPolicy(motor_teacher(body, complex, warm_start=True))
    if teacher:
        policies["teacher"] = tpol
        policies["labels"] = DesiredPolicy(motor_teacher(body, complex, warm_start=True))
    controllers = {k: MotorController(m, features, p, duration) for k, p in policies.items()}
    reports = {k: ReachReport(complex, bar=bar) for k in policies}
    rng = np.random.default_rng([EVAL_STREAM, int(seed)])
    push_rng = np.random.default_rng([EVAL_STREAM, int(seed), 1])
    first_push = int(round((duration + PUSH_AFTER_S) / m.opt.timestep))
    if push and first_push >= steps:
        raise BiolabError(f"a push {PUSH_AFTER_S:g} s after the {duration:g} s plan falls outside the {settle:g} s trial; "
                          "give a longer settle")
    if training_targets:
        chunks = -(-int(attrs["n"]) // int(attrs["chunk"]))
        if n > chunks:
            raise BiolabError(f"the training set has {chunks} chunks; ask for at most --n {chunks} training targets")
    tone = body.neck_tone()
    state = np.empty(mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_INTEGRATION))
    targets, seconds = [], {k: 0.0 for k in reports}
    threads = torch.get_num_threads()
    # One sample per step: a single thread is fastest; more only contend (10x slower on 2 cores).
    # The same for BLAS under the teacher's static optimisations.
    torch.set_num_threads(1)
    blas = threadpool_limits(1, user_api="blas")
    try:
        for _ in tqdm(range(n), desc=f"eval motor {complex}", unit="trial", disable=not progress):
            if training_targets:
                rng = np.random.default_rng([int(attrs["seeds"]["data"]), len(targets)])
            target = draw_reach(body, complex, rng, tone)
            targets.append(target.tolist())
            direction = push_rng.standard_normal(3)
            pulse = None if not push else (push * direction / np.linalg.norm(direction), first_push,
                                           first_push + int(round(PUSH_S / m.opt.timestep)))
            mujoco.mj_getState(m, d, state, mujoco.mjtState.mjSTATE_INTEGRATION)
            for i, (k, controller) in enumerate(controllers.items()):
                # Every policy starts from the same state; the first carries the last trial's over.
                if i:
                    mujoco.mj_setState(m, d, state, mujoco.mjtState.mjSTATE_INTEGRATION)
                    mujoco.mj_forward(m, d)
                seconds[k] += _run(body, controller, target, steps, bar, reports[k],
                                   tpol if k == "teacher" else None, pulse)
    finally:
        torch.set_num_threads(threads)
        blas.restore_original_limits()
    summaries = {k: {**r.summary(), "step_ms": 1e3 * seconds[k] / (n * steps)} for k, r in reports.items()}
    return {"complex": complex, "n": n, "seed": int(seed), "training_targets": training_targets,
            "bar_m": bar, "settle_s": settle, "push_n": push,
            "reflex": reflex is not None, **_voluntary_training(voluntary),
            "coordination_options": None if coordination is None else coordination.meta.get("config", {}).get("coordination_options"),
            "coordination_omega": None if coordination is None else policies["coordination"].omega,
            "policies": list(reports), **summaries,
            "trials": {"target": targets, **{k: {"final_error": r.final_error, "effort": r.effort,
                                                 "arrival": r.arrival} for k, r in reports.items()}}}


def evaluate_head(voluntary=None, reflex=None, coordination=None, n: int = DEFAULT_N, seed: int = DEFAULT_SEED,
                  teacher: bool = True, body=None, hold_s: float | None = None, coordination_omega: float | None = None,
                  progress: bool = True) -> dict:
    """Turn the head to ``n`` unseen gaze directions with the neck's DNNs and (``teacher``) with the
    teacher, and hold each: the neck's bar (:mod:`biolab.control.head_trials`).

    All run :func:`~biolab.control.head_turn_trials` on the same seed, so the same gaze directions
    (``default_rng(seed)``; training chunks come from ``default_rng([seed, k])``), from the upright
    head at rest. Each network is a :class:`~biolab.control.HeadController`: ``"network"`` with
    ``voluntary`` (and ``reflex``, optional; with it ``"voluntary"`` runs that DNN alone too) in
    place of the whole teacher, ``"coordination"``
    with ``coordination`` in place of its static optimisation, at the task law's bandwidth
    ``coordination_omega`` (default :data:`~biolab.control.policy.NECK_COORDINATION_OMEGA`);
    ``hold_s`` is the hold after the turn (default the bar's 10 s).

    Returns
    -------
    dict
        ``{"complex": "neck", "n", "seed", "bar_deg", "turn_s", "hold_s", "reflex", "policies",
        "network"/"voluntary"/"coordination"/"teacher": summary, "trials"}``, the summaries those of
        :class:`~biolab.control.HeadTurnReport` plus ``step_ms`` (each policy's only when run).
    """
    import torch
    from threadpoolctl import threadpool_limits

    from ..body import build_body
    from ..control import HeadController, head_turn_trials
    from ..control.head_trials import BAR_DEG, HOLD_S, TURN_BAR_S
    from ..control.policy import NECK_COORDINATION_OMEGA

    if voluntary is None and coordination is None:
        raise BiolabError("no neck model given; give the neck's voluntary or coordination DNN")
    n = check_range("eval motor", "n", n, 1, 100_000, integer=True)
    hold_s = HOLD_S if hold_s is None else hold_s
    omega = NECK_COORDINATION_OMEGA if coordination_omega is None else coordination_omega
    body = body or build_body()
    runs = {}
    if voluntary is not None:
        runs["network"] = {"voluntary": voluntary, "reflex": reflex}
        if reflex is not None:
            runs["voluntary"] = {"voluntary": voluntary}
    if coordination is not None:
        runs["coordination"] = {"coordination": coordination, "coordination_omega": omega}
    if teacher:
        runs["teacher"] = {}
    threads = torch.get_num_threads()
    torch.set_num_threads(1)            # one sample per step: more threads only contend
    blas = threadpool_limits(1, user_api="blas")
    try:
        reports = {k: head_turn_trials(body, n=n, seed=seed, hold_s=hold_s, controller_factory=HeadController,
                                       progress=progress, **options) for k, options in runs.items()}
    finally:
        torch.set_num_threads(threads)
        blas.restore_original_limits()
    first = next(iter(reports.values()))
    return {"complex": "neck", "n": n, "seed": int(seed), "bar_deg": BAR_DEG, "turn_s": TURN_BAR_S, "hold_s": hold_s,
            "reflex": reflex is not None, **_voluntary_training(voluntary),
            "coordination_options": None if coordination is None else coordination.meta.get("config", {}).get("coordination_options"),
            "coordination_omega": None if coordination is None else omega, "policies": list(reports),
            **{k: {**r.summary(), "step_ms": r.summary()["ms_per_step_median"]} for k, r in reports.items()},
            "trials": {"yaw_deg": first.yaw, "pitch_deg": first.pitch,
                       **{k: {"error_turn_deg": r.error_turn, "error_hold_max_deg": r.error_hold_max,
                              "error_final_deg": r.error_final, "effort": r.effort} for k, r in reports.items()}}}


def _voluntary_training(voluntary) -> dict:
    """How the voluntary DNN was trained: on the static optimisation's objective or on the labels
    (``voluntary_objective``), and the task law it learnt (``voluntary_omega``, rad/s): the
    recorded problem's for the objective, the teacher's for the labels; ``None`` for data made
    before the settings (10/s)."""
    if voluntary is None:
        return {"voluntary_objective": None, "voluntary_omega": None}
    objective = bool(voluntary.meta.get("config", {}).get("objective", False))
    attrs = voluntary.meta.get("dataset_attrs", {})
    return {"voluntary_objective": objective, "voluntary_omega": attrs.get("problem_omega" if objective else "teacher_omega")}


def _network_name(result: dict) -> str:
    name = "voluntary + reflex DNNs" if result["reflex"] else "voluntary DNN"
    details = (["trained on the objective"] if result.get("voluntary_objective") else []) + (
        [f"data at task law ω {result['voluntary_omega']:g}/s"] if result.get("voluntary_omega") is not None else [])
    return name + (f" ({'; '.join(details)})" if details else "")


def _coordination_name(result: dict) -> str:
    options = [k if v is True else f"{k} {v:g}" if isinstance(v, float) else f"{k} {v}"
               for k, v in (recorded_options(result.get("coordination_options")) or {}).items()
               if v and v != COORDINATION_DEFAULTS[k]]
    if result.get("coordination_omega") is not None:
        options.append(f"task law ω {result['coordination_omega']:g}/s")
    return "coordination DNN (" + "; ".join(options + ["teacher's torque computed"]) + ")"


def _table(result: dict, title: str, cols: list, name: dict, rows: list) -> str:
    lines = [title, "", "| | " + " | ".join(name[c] for c in cols) + " |", "|---|" + "---|" * len(cols)]
    lines += [f"| {label} | " + " | ".join(fmt(result[c]) for c in cols) + " |" for label, fmt in rows]
    if "teacher" in result:
        for k in ("network", "coordination"):
            if k in result:
                lines += ["", f"The {name[k]} controller's step takes {result[k]['step_ms'] / result['teacher']['step_ms']:.3f}× "
                          "the teacher's, measured in the same process on the same trials."]
    return "\n".join(lines)


def _markdown_head(result: dict) -> str:
    cols = [k for k in ("network", "voluntary", "coordination", "teacher") if k in result]
    deg = lambda v: "–" if v is None else f"{v:.2f}°"  # noqa: E731
    rows = [(f"error {result['turn_s']:g} s after the start, median", lambda s: deg(s["error_turn_median_deg"])),
            ("the same, 95th pct", lambda s: deg(s["error_turn_p95_deg"])),
            (f"within {result['bar_deg']:g}°", lambda s: f"{100 * s['within_bar']:.0f}%"),
            (f"largest error over the {result['hold_s']:g} s hold, median", lambda s: deg(s["error_hold_max_median_deg"])),
            ("the same, 95th pct", lambda s: deg(s["error_hold_max_p95_deg"])),
            ("error at the end, median", lambda s: deg(s["error_final_median_deg"])),
            ("head roll over the hold, 95th pct", lambda s: deg(s["roll_max_p95_deg"])),
            ("effort (mean activation)", lambda s: f"{s['effort_mean_activation']:.3f}"),
            ("torque residual (relative), median", lambda s: "–" if s["relative_residual_median"] is None
             else f"{s['relative_residual_median']:.3f}"),
            ("control step (MuJoCo step included)", lambda s: f"{s['step_ms']:.2f} ms")]
    name = {"network": _network_name(result), "voluntary": "its voluntary DNN alone",
            "coordination": _coordination_name(result), "teacher": "teacher"}
    return _table(result, f"neck: {result['n']} unseen gaze directions (seed {result['seed']}), head turns held "
                  f"{result['hold_s']:g} s", cols, name, rows)


def markdown(result: dict) -> str:
    """The evaluation as a Markdown table, the policies side by side."""
    if result["complex"] == "neck":
        return _markdown_head(result)
    cols = [k for k in ("network", "voluntary", "coordination", "labels", "teacher") if k in result]
    cm = lambda v: "–" if v is None else f"{100 * v:.1f} cm"  # noqa: E731
    rows = [("final error, median", lambda s: cm(s["final_error_median_m"])),
            ("final error, 95th pct", lambda s: cm(s["final_error_p95_m"])),
            (f"within {100 * result['bar_m']:.0f} cm", lambda s: f"{100 * s['within_bar']:.0f}%"),
            ("arrival (stays within bar), median", lambda s: "never" if not np.isfinite(s["arrival_median_s"])
             else f"{s['arrival_median_s']:.2f} s"),
            *([("largest error from the push on, median", lambda s: cm(s["after_push_median_m"])),
               ("the same, 95th pct", lambda s: cm(s["after_push_p95_m"]))] if result.get("push_n") else []),
            ("effort (mean activation)", lambda s: f"{s['effort_mean_activation']:.3f}"),
            ("reach distance, median", lambda s: cm(s["distance_median_m"])),
            ("control step (MuJoCo step included)", lambda s: f"{s['step_ms']:.2f} ms")]
    name = {"network": _network_name(result), "voluntary": "its voluntary DNN alone", "coordination": _coordination_name(result),
            "labels": "the labels executed (a perfect voluntary DNN)", "teacher": "teacher"}
    which = "training targets (diagnostic)" if result.get("training_targets") else f"unseen targets (seed {result['seed']})"
    pushed = (f", a {result['push_n']:g} N pulse {PUSH_AFTER_S:g} s after the plan's end" if result.get("push_n") else "")
    return _table(result, f"{result['complex']}: {result['n']} {which}{pushed}, error {result['settle_s']:.1f} s after the start",
                  cols, name, rows)


def save(result: dict, out_dir) -> Path:
    """Write ``motor_eval.json`` and ``motor_eval.md`` into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "motor_eval.json").write_text(json.dumps(result, indent=1, default=float))
    (out / "motor_eval.md").write_text(markdown(result) + "\n")
    return out
