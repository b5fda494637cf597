"""``biolab synth motor``: the motor DNNs' training set, teacher rollouts chunk by chunk, resumable.

One *trial* is a reach of one limb, simulated with gravity and muscle dynamics
(:class:`~biolab.control.MotorController`'s step pattern): a random reachable start and target
(:func:`~biolab.control.start_random_reach`), the teacher (:func:`~biolab.control.motor_teacher`)
following a minimum-jerk plan of ``duration`` seconds and then holding, for ``settle`` seconds in
all. For the neck a trial is a head turn (:class:`~biolab.control.HeadController`, its teacher
and its minimum-jerk turn of :data:`~biolab.control.head.TURN_S`) to a gaze direction drawn
uniformly in the neck's range, and a chunk is one session of turns: the first from the upright
head at rest, each next from where the last ended, so the turns start from held orientations
across the range as the cannon's do (``attrs["trial_definition"]``). Every control step is a sample:

- inputs: the voluntary DNN's and the reflex DNN's (:mod:`biolab.control.features`);
- labels: the teacher's activation change ``Δa`` for that state (its static optimisation's
  activations minus the current ones), and its *desired* activations, the same optimisation
  without the one-step bounds of activation dynamics (``Command.desired``), which the DNNs learn
  (:mod:`biolab.control.features` says why).

So that the samples cover states around the teacher's path and not only on it (a network that
imitates it drifts off the path and must know the way back), the executed activations are the
teacher's plus temporally correlated noise (an Ornstein-Uhlenbeck process, time constant
:data:`NOISE_TAU_S`, spread drawn per trial in ``[0, noise]``), while the labels stay the
teacher's own clean response (DART, Laskey et al. 2017). Later chunks may be executed by a trained
voluntary DNN instead (``executor``, DAgger, Ross et al. 2011): the network drives the limb, plus
the same noise, and the teacher labels every state it visits, so the data cover the states the
network's own mistakes lead to. A coordination DNN can drive them too: it needs no labels at all,
only the static optimisation's problem ``factor`` at the states it visits, so its DAgger data are
as exact as the teacher's. In a share ``push_share`` of the trials
a force pulse on the effector's body during the hold (random direction, magnitude in
``push_n`` newtons, :data:`PUSH_S` long) makes the muscles stretch: those are the reflex DNN's
informative samples.

Format ``biolab.motor/5`` (zarr group, first axis trials, chunked by ``attrs["chunk"]`` trials)
--------------------------------------------------------------------------------------------
``voluntary``  (n, S, Fv) float32 voluntary state per step (S = settle / timestep steps): the
                voluntary DNN's inputs, then the current activations (:mod:`biolab.control.features`)
``reflex``     (n, S, Fr) float32 reflex inputs per step (zero before the hold)
``delta``      (n, S, M)  float32 the teacher's Δa per step
``desired``    (n, S, M)  float32 the teacher's desired activations per step
``target``     (n, 3)     target, world frame (m); the neck: the gaze direction (unit vector)
``start``      (n, 3)     effector position at the start (m); the neck: the head's forward axis
``final_error`` (n,)      teacher's distance to the target at the end (m); the neck: the angle
                          between the head's forward axis and the gaze (rad)
``noise``      (n,)       the trial's noise spread (activation)
``push``       (n, 3)     the pulse's force (N), zero when none
``push_time``  (n,)       its start, seconds after the reach's start
``executor``   (n,)       who drove the trial: -1 the teacher, i ≥ 0 ``attrs["executors"][i]``
``torque``     (n, K, D)  float32 at every :data:`FACTOR_EVERY`-th step (K of them), the generalized
                forces the muscles must add (``Demand.torque``, N·m), one per joint of the complex
``factor``     (n, K, D, M+1) float32 at the same steps, ``[C | d]`` of ``Demand.residual_factor``,
``limits``     (n, K, D, D)  float32 and its ``B``: ``min_{μ ≥ 0} ‖C a − d + B μ‖²`` is the static
                optimisation's residual term for any activations ``a`` (one-sided joint-limit
                forces ``μ``), what the coordination DNN is trained on (:mod:`biolab.train.motor`)
``task``       (n, K, 3, D)  float32 and ``Demand.task_factor``: the effector's share of that residual

attrs: ``complex``, ``teacher_tone`` and ``teacher_effort_weight`` (the static optimisation's
``a_rest`` and ``w``), ``teacher_omega`` and ``problem_omega`` (the task laws of the labels and of
the recorded problem, :class:`MotorSynthConfig`), ``features`` (``{"voluntary": Fv, "reflex": Fr, "muscles": M, "steps": S,
"hold_step": H, "dofs": D, "factor_every": E, "factor_steps": K}``; the hold starts at step H;
``torque`` and ``factor`` hold steps 0, E, 2E, …), the rollout settings, ``seeds``,
``executors`` (the voluntary models that drove chunks: file and sha256) and
``feature_definition``. Chunk ``k``'s trials come from ``numpy.random.default_rng([seed, k])``
and the chunk's executor alone, so a resumed run equals an uninterrupted one byte for byte, and
the same sequence of commands gives the same dataset.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from functools import partial
from pathlib import Path

import mujoco
import numpy as np

from ..body.groups import LIMBS
from ..errors import BiolabError, check_range
from . import store

#: Complexes with motor DNN data: the four limbs (reaches) and the neck (head turns).
COMPLEXES = LIMBS + ("neck",)
DEFAULT_CHUNK = 8            # trials per chunk: 4,000 samples
#: Steps between recorded static optimisation problems (``torque``, ``factor``). Consecutive
#: 2 ms steps pose nearly the same problem, and each costs (D, M+1+D) floats, 16 KB on the arm:
#: every 2nd step halves the store (4 MB per arm trial before compression); the coordination
#: DNN's measured results (docs/motor_networks.md) used every 2nd step.
FACTOR_EVERY = 2
NOISE_TAU_S = 0.05
PUSH_S = 0.04
#: Defaults of the rollouts; the largest noise spread per kind of complex (NOISE_NECK says why the
#: neck's is smaller); pulse magnitudes per complex (a leg is heavier than an arm).
DEFAULTS = dict(push_share=0.5)
NOISE_LIMB = 0.02
#: The neck holds the head with a few weak muscles near their capacity in large turns (activations
#: 0.3 holding a 30° yaw): at the limbs' 0.02 one of four test turns ended 16° off, at 0.005 the
#: turns beyond 30° of yaw ended 5-8° off where the teacher without noise ends 1°. Enough to visit
#: the states around the teacher's path, and the failures a network's errors lead to.
NOISE_NECK = 0.005
NOISE = {"limbs": NOISE_LIMB, "neck": NOISE_NECK}
PUSH_N = {"left_arm": (5.0, 30.0), "right_arm": (5.0, 30.0), "left_leg": (20.0, 100.0), "right_leg": (20.0, 100.0),
          "neck": (2.0, 10.0)}

LAYOUT = store.Layout(
    format="biolab.motor/5",
    arrays={
        "voluntary": (lambda f: (f["steps"], f["voluntary"]), "float32"),
        "reflex": (lambda f: (f["steps"], f["reflex"]), "float32"),
        "delta": (lambda f: (f["steps"], f["muscles"]), "float32"),
        "desired": (lambda f: (f["steps"], f["muscles"]), "float32"),
        "target": (lambda f: (3,), "float32"),
        "start": (lambda f: (3,), "float32"),
        "final_error": (lambda f: (), "float32"),
        "noise": (lambda f: (), "float32"),
        "push": (lambda f: (3,), "float32"),
        "push_time": (lambda f: (), "float32"),
        "executor": (lambda f: (), "int16"),
        "torque": (lambda f: (f["factor_steps"], f["dofs"]), "float32"),
        "factor": (lambda f: (f["factor_steps"], f["dofs"], f["muscles"] + 1), "float32"),
        "limits": (lambda f: (f["factor_steps"], f["dofs"], f["dofs"]), "float32"),
        "task": (lambda f: (f["factor_steps"], 3, f["dofs"]), "float32"),
    },
    identity=("format", "complex", "features", "chunk", "seeds", "duration_s", "settle_s", "timestep",
              "teacher_tone", "teacher_effort_weight", "teacher_omega", "problem_omega", "noise", "push_share", "push_n", "body"),
    make="biolab synth motor --complex left_arm --n N -o",
    merge_latest=("hold_step",),
    # Before the task-law settings every teacher ran, and posed its problem, at 10/s (TASK_OMEGA, HEAD_OMEGA).
    legacy={"teacher_omega": 10.0, "problem_omega": 10.0},
)


def check_complex(name: str) -> str:
    if name not in COMPLEXES:
        raise BiolabError(f"motor data: {name!r} is not a complex; choose one of {', '.join(COMPLEXES)}")
    return name


@dataclass(frozen=True)
class MotorSynthConfig:
    """Everything a motor dataset's content depends on (stored in its attrs).

    Attributes
    ----------
    complex:
        ``left_arm``, ``right_arm``, ``left_leg``, ``right_leg`` (reaches) or ``neck`` (head turns).
    seed:
        Data seed: the trials of chunk k come from ``(seed, k)``.
    chunk:
        Trials per chunk.
    duration, settle:
        Seconds of the minimum-jerk plan (default: a reach's 0.6, a head turn's
        :data:`~biolab.control.head.TURN_S`), and of the whole trial (1.0).
    noise:
        Largest noise spread added to the executed activations (0: pure teacher rollouts;
        default :data:`NOISE` of the complex).
    push_share:
        Share of trials with a force pulse on the effector during the hold.
    omega:
        The teacher's task-law bandwidth (rad/s): the stiffness of the law whose demand it meets
        (its labels). Default the complex's teacher's: :data:`~biolab.control.head.HEAD_OMEGA`
        for the neck, :data:`~biolab.control.teacher.TASK_OMEGA` for the limbs. A stiffer
        teacher is fragile under the data's noise (docs/motor_networks.md: at 40/s a third of
        the neck's turns ended more than 20° off).
    problem_omega:
        The task law at which the recorded problem (``torque``, ``factor``, ``limits``,
        ``task``) is posed, at the states the executor visits; default ``omega``, the teacher's
        own problem, which its labels solve. A network trained on the problem without computing
        the demand itself (the voluntary DNN on the objective, :mod:`biolab.train.motor`)
        inherits this law: so its data can be driven by the robust teacher while posing the
        stiffer law the coordination DNN runs with.
    executor:
        A trained voluntary or coordination DNN (``voluntary/model.pt`` or
        ``coordination/model.pt`` of ``biolab train motor``) that drives the chunks this run adds
        (DAgger); ``None``: the teacher drives them. Not part of the dataset's
        identity: each trial records its executor.
    """

    complex: str = "left_arm"
    seed: int = 0
    chunk: int = DEFAULT_CHUNK
    duration: float | None = None
    settle: float | None = None
    noise: float | None = None
    push_share: float = DEFAULTS["push_share"]
    omega: float | None = None
    problem_omega: float | None = None
    executor: str | None = None

    def __post_init__(self):
        from ..control.evaluate import REACH_DURATION_S, SETTLE_S
        from ..control.head import HEAD_OMEGA, TURN_S

        check_complex(self.complex)
        if self.duration is None:
            object.__setattr__(self, "duration", TURN_S if self.complex == "neck" else REACH_DURATION_S)
        if self.noise is None:
            object.__setattr__(self, "noise", NOISE["neck" if self.complex == "neck" else "limbs"])
        if self.omega is None:
            from ..control.teacher import TASK_OMEGA

            object.__setattr__(self, "omega", HEAD_OMEGA if self.complex == "neck" else TASK_OMEGA)
        object.__setattr__(self, "omega", float(check_range("synth motor", "omega", self.omega, 1, 50)))
        problem = self.omega if self.problem_omega is None else self.problem_omega
        object.__setattr__(self, "problem_omega", float(check_range("synth motor", "problem_omega", problem, 1, 50)))
        check_range("synth motor", "seed", self.seed, 0, 2**63 - 1, integer=True)
        check_range("synth motor", "chunk", self.chunk, 1, 1 << 16, integer=True)
        check_range("synth motor", "noise", self.noise, 0.0, 0.5)
        check_range("synth motor", "push_share", self.push_share, 0.0, 1.0)
        object.__setattr__(self, "duration", float(self.duration))
        object.__setattr__(self, "settle", float(SETTLE_S if self.settle is None else self.settle))
        check_range("synth motor", "duration", self.duration, 0.05, 10.0)
        check_range("synth motor", "settle", self.settle, self.duration, 60.0)

    def attrs(self, body) -> dict:
        from ..control import MotorFeatures
        from ..control.head import HEAD_FLOOR
        from ..control.policy import MOTOR_TONE
        from ..control.static_opt import EFFORT_WEIGHT
        from ..control.features import __doc__ as definition

        f = MotorFeatures.of(body, self.complex)
        dt = float(body.model.opt.timestep)
        steps = int(round(self.settle / dt))
        return {"format": LAYOUT.format, "complex": self.complex, "chunk": self.chunk,
                "features": {"voluntary": f.voluntary_size, "reflex": f.reflex_size, "muscles": f.muscles,
                             "steps": steps, "hold_step": int(np.ceil(self.duration / dt - 1e-9)),
                             "dofs": len(f.dofs), "factor_every": FACTOR_EVERY,
                             "factor_steps": -(-steps // FACTOR_EVERY)},
                "seeds": {"data": self.seed}, "duration_s": self.duration, "settle_s": self.settle,
                "timestep": dt, "teacher_tone": HEAD_FLOOR if self.complex == "neck" else MOTOR_TONE, "teacher_effort_weight": EFFORT_WEIGHT,
                "teacher_omega": self.omega, "problem_omega": self.problem_omega, "noise": self.noise, "noise_tau_s": NOISE_TAU_S, "push_share": self.push_share,
                "push_n": list(PUSH_N[self.complex]), "push_s": PUSH_S,
                "body": {"nq": int(body.model.nq), "nu": int(body.model.nu)},
                "muscles": body.group(self.complex).muscle_names(body.model),
                "label_definition": "delta = teacher's activation for the next step minus the current activation; "
                                    "desired = its static optimisation with bounds [0, 1]",
                "trial_definition": NECK_TRIALS if self.complex == "neck" else REACH_TRIALS,
                "feature_definition": definition, "code_version": store.code_version()}

    def to_dict(self) -> dict:
        return asdict(self)


class _Demonstrator:
    """The teacher as a policy that records each step and executes a noisy, pushed version."""

    def __init__(self, teacher, steps: int, sigma: float, push, push_time: float, rng, dt: float, executor=None,
                 problem_omega: float | None = None):
        self.teacher, self.sigma, self.push, self.push_time, self.rng, self.dt = teacher, sigma, push, push_time, rng, dt
        self.problem_omega = None if problem_omega == teacher.omega else problem_omega
        self.executor = executor
        self.phi = np.exp(-dt / NOISE_TAU_S)
        self.k, self.steps = 0, steps
        self.body_id = teacher.model.site_bodyid[teacher.site]

    def reset(self) -> None:
        n = len(self.teacher.actuators)
        self.noise = self.sigma * self.rng.standard_normal(n)
        self.rows = None

    def __call__(self, controller, data, reference) -> np.ndarray:
        f, k = controller.features, self.k
        if self.rows is None:
            self.rows = {"voluntary": np.empty((self.steps, f.voluntary_size), np.float32),
                         "reflex": np.empty((self.steps, f.reflex_size), np.float32),
                         "delta": np.empty((self.steps, f.muscles), np.float32),
                         "desired": np.empty((self.steps, f.muscles), np.float32)}
            K = -(-self.steps // FACTOR_EVERY)
            self.rows["torque"] = np.empty((K, len(f.dofs)), np.float32)
            self.rows["factor"] = np.empty((K, len(f.dofs), f.muscles + 1), np.float32)
            self.rows["limits"] = np.empty((K, len(f.dofs), len(f.dofs)), np.float32)
            self.rows["task"] = np.empty((K, 3, len(f.dofs)), np.float32)
        cmd = self.teacher.command(data, *reference, desired=True)
        if k % FACTOR_EVERY == 0:
            problem = (cmd.demand if self.problem_omega is None
                       else self.teacher.demand(data, *reference, omega=self.problem_omega))
            C, d, B = problem.residual_factor()
            self.rows["torque"][k // FACTOR_EVERY] = problem.torque
            self.rows["factor"][k // FACTOR_EVERY] = np.concatenate([C, d[:, None]], axis=1)
            self.rows["limits"][k // FACTOR_EVERY] = B
            self.rows["task"][k // FACTOR_EVERY] = problem.task_factor()
        delta = cmd.solution.activation - data.act[f.actadr]
        self.rows["voluntary"][k] = f.voluntary(data, reference)
        self.rows["reflex"][k] = f.reflex(data, controller.held)
        self.rows["delta"][k] = delta
        self.rows["desired"][k] = cmd.desired
        t = data.time - controller.start_time
        data.xfrc_applied[self.body_id, :3] = self.push if self.push_time <= t < self.push_time + PUSH_S else 0.0
        self.noise = self.phi * self.noise + self.sigma * np.sqrt(1 - self.phi ** 2) * self.rng.standard_normal(len(delta))
        self.k += 1
        executed = delta if self.executor is None else self.executor(controller, data, reference)
        return executed + self.noise


REACH_TRIALS = ("a reach from a random reachable start posture at rest (neck at its tone) to a random reachable "
                "target; target and start: effector positions (m), final_error: distance (m)")
NECK_TRIALS = ("a head turn to a gaze direction uniform in the neck's range; a chunk is one session, its first turn "
               "from the upright head at rest (neck at its tone), each next from where the last ended; target: the "
               "gaze direction, start: the head's forward axis (unit vectors, world), final_error: their angle (rad)")


class _Reaches:
    """A chunk's trials of a limb: each from a random start posture (:func:`~biolab.control.draw_reach`)."""

    def __init__(self, body, complex: str, rng, executor, omega: float):
        from ..control import motor_teacher

        self.body, self.complex, self.rng, self.tone = body, complex, rng, body.neck_tone()
        # Warm starts carry over from trial to trial within the chunk only: a resumed run's chunks
        # start as an uninterrupted run's do.
        self.teacher, self.executor = motor_teacher(body, complex, warm_start=True, omega=omega), executor

    def draw(self) -> np.ndarray:
        from ..control import draw_reach

        return draw_reach(self.body, self.complex, self.rng, self.tone)

    def begin(self, controller, data, target) -> np.ndarray:
        controller.reset(data, target)
        return data.site_xpos[controller.features.site].copy()

    def error(self, controller, data, target) -> float:
        return float(np.linalg.norm(target - data.site_xpos[controller.features.site]))


class _HeadTurns:
    """A chunk's trials of the neck: one session of head turns (:data:`NECK_TRIALS`), planned and
    taught by a :class:`~biolab.control.HeadController`."""

    def __init__(self, body, duration: float, rng, executor, omega: float):
        from ..control import CoordinationPolicy, HeadController

        m, d, neck = body.model, body.data, body.group("neck").actuators
        self.body, self.rng = body, rng
        self.head = HeadController(body, omega=omega, turn=duration)
        self.teacher = self.head.teacher
        # An executor meets the demand of the head's own teacher, whose posture follows each turn.
        self.executor = (CoordinationPolicy(executor.model, self.teacher, executor.omega)
                         if isinstance(executor, CoordinationPolicy) else executor)
        body.reset()
        d.act[m.actuator_actadr[neck]] = d.ctrl[neck] = body.neck_tone()
        mujoco.mj_forward(m, d)

    def draw(self) -> np.ndarray:
        from ..control.head import PITCH_RANGE_DEG, YAW_RANGE_DEG, gaze_direction

        yaw, pitch = self.rng.uniform(-YAW_RANGE_DEG, YAW_RANGE_DEG), self.rng.uniform(-PITCH_RANGE_DEG, PITCH_RANGE_DEG)
        return gaze_direction(self.body, yaw, pitch, self.head.forward)

    def begin(self, controller, data, target) -> np.ndarray:
        mujoco.mj_forward(self.body.model, data)      # the turn starts from the head's frame now (as a reach's)
        self.head.aim(data, target, restart=True)
        controller.follow(data, self.head.reference)
        return self._forward(data)

    def error(self, controller, data, target) -> float:
        return float(np.arccos(np.clip(self._forward(data) @ target, -1.0, 1.0)))

    def _forward(self, data) -> np.ndarray:
        from ..control.head import FORWARD_LOCAL

        return data.site_xmat[self.head.site].reshape(3, 3) @ np.asarray(FORWARD_LOCAL)


def make_chunk(cfg: MotorSynthConfig, body, k: int, rows: int | None = None, on_trial=None,
               executor=None, executor_index: int = -1) -> dict:
    """Chunk ``k``'s arrays: its first ``rows`` trials (all ``cfg.chunk`` by default), driven by
    the teacher or by ``executor`` (a :class:`~biolab.control.NetworkPolicy` or
    :class:`~biolab.control.CoordinationPolicy`, recorded as ``executor_index``)."""
    from ..control import MotorController, MotorFeatures

    rng = np.random.default_rng([cfg.seed, k])
    m, d = body.model, body.data
    features = MotorFeatures.of(body, cfg.complex)
    trials = (_HeadTurns(body, cfg.duration, rng, executor, cfg.omega) if cfg.complex == "neck"
              else _Reaches(body, cfg.complex, rng, executor, cfg.omega))
    dt = float(m.opt.timestep)
    steps = int(round(cfg.settle / dt))
    lo, hi = PUSH_N[cfg.complex]
    out = {name: [] for name in LAYOUT.arrays}
    for _ in range(cfg.chunk if rows is None else rows):
        target = trials.draw()
        sigma = rng.uniform(0.0, cfg.noise)
        pushed = rng.uniform() < cfg.push_share
        direction = rng.standard_normal(3)
        force = direction / np.linalg.norm(direction) * rng.uniform(lo, hi) * pushed
        push_time = rng.uniform(cfg.duration, max(cfg.duration, cfg.settle - 0.15)) if pushed else np.inf
        demo = _Demonstrator(trials.teacher, steps, sigma, force, push_time, rng, dt, trials.executor, cfg.problem_omega)
        controller = MotorController(m, features, demo, cfg.duration)
        start = trials.begin(controller, d, target)
        for _ in range(steps):
            controller.step(d)
        d.xfrc_applied[:] = 0.0
        for name, value in demo.rows.items():
            out[name].append(value)
        out["target"].append(target)
        out["start"].append(start)
        out["final_error"].append(trials.error(controller, d, target))
        out["noise"].append(sigma)
        out["push"].append(force)
        out["push_time"].append(push_time if pushed else 0.0)
        out["executor"].append(executor_index)
        if on_trial:
            on_trial()
    return {name: np.asarray(v, dtype=LAYOUT.arrays[name][1]) for name, v in out.items()}


def _load_executor(cfg: MotorSynthConfig, body):
    """The executor's policy and its ``attrs["executors"]`` entry, checked (``None`` for the teacher)."""
    if cfg.executor is None:
        return None, None
    from ..control import CoordinationPolicy, NetworkPolicy, motor_teacher
    from ..control.features import MotorFeatures
    from ..control.policy import check_motor_model
    from ..train.model_file import load_model, trained_for

    path = Path(cfg.executor)
    hint = "give the voluntary/model.pt or coordination/model.pt of `biolab train motor`"
    if not path.is_file():
        raise BiolabError(f"executor {path} is not a model file; {hint}")
    model = load_model(path)
    part, trained = trained_for(model)
    if part not in ("voluntary", "coordination") or trained != cfg.complex:
        raise BiolabError(f"executor {path} is not a {cfg.complex} voluntary or coordination motor DNN; "
                          f"{hint} run on {cfg.complex} data")
    check_motor_model(model, MotorFeatures.of(body, cfg.complex), cfg.complex, part, who=f"executor {path}")
    entry = {"model": str(path.resolve()), "sha256": store.file_sha256(path)}
    if part == "voluntary":
        return NetworkPolicy(model), entry
    # The coordination DNN meets a teacher's demand: its own, so the recording teacher's warm start
    # is not disturbed; with the task law it runs with (and is recorded with) in closed loop. The
    # neck's is the head controller's teacher, whose posture follows each turn (_HeadTurns binds it).
    if cfg.complex == "neck":
        from ..control import HeadController
        from ..control.policy import NECK_COORDINATION_OMEGA

        policy = CoordinationPolicy(model, HeadController(body).teacher, NECK_COORDINATION_OMEGA)
    else:
        policy = CoordinationPolicy(model, motor_teacher(body, cfg.complex))
    return policy, {**entry, "task_omega": policy.omega}


def _executor_index(group, entry) -> int:
    """``entry``'s index in the dataset's ``attrs["executors"]``, added there if new; -1: the teacher."""
    if entry is None:
        return -1
    executors = list(group.attrs.get("executors", []))
    if entry not in executors:
        executors.append(entry)
        group.attrs["executors"] = executors
    return executors.index(entry)


def chunk_maker(cfg_dict: dict, executor_index: int):
    """``make(k, rows)`` of a Ray actor: its own body, teacher and executor
    (:mod:`biolab.data.distributed`)."""
    from ..body import build_body

    cfg = MotorSynthConfig(**cfg_dict)
    body = build_body()
    executor, _ = _load_executor(cfg, body)
    return lambda k, rows: make_chunk(cfg, body, k, rows, executor=executor, executor_index=executor_index)


def synthesize_motor(out, n: int, cfg: MotorSynthConfig = MotorSynthConfig(), progress: bool = True,
                     body=None, ray_address: str | None = None, workers: int | None = None) -> Path:
    """Make (or resume, or extend) the motor dataset of ``n`` trials at ``out``.

    Parameters
    ----------
    out:
        The dataset folder (new, empty, or an earlier run's with the same ``cfg``).
    n:
        Trials wanted in total (each gives ``settle / timestep`` samples).
    cfg:
        The synthesis configuration.
    progress:
        Show a tqdm bar (trials, rate, ETA; with Ray it moves a chunk at a time).
    body:
        A :func:`~biolab.body.build_body` body to reuse (default: a new one).
    ray_address:
        None: synthesize in this process. ``"local"``: start Ray on this machine's cores.
        Otherwise the address of a running Ray cluster. Each actor builds its own body; the
        dataset equals the single-process one.
    workers:
        Ray actors (default: the cluster's CPUs).

    Returns
    -------
    Path
        ``out``; ``attrs["n"] >= n`` on return.
    """
    from threadpoolctl import threadpool_limits
    from tqdm.auto import tqdm

    from ..body import build_body

    n = check_range("synth motor", "n", n, 1, 10**8, integer=True)
    if ray_address is not None:
        from .distributed import check_workers

        check_workers(workers)
    body = body or build_body()
    executor, entry = _load_executor(cfg, body)
    group, done = store.create_or_resume(out, n, cfg.attrs(body), LAYOUT)
    if done >= n:
        return Path(out)
    index = _executor_index(group, entry)
    first = done // cfg.chunk        # a partial last chunk of an earlier, smaller run is redone
    bar = tqdm(total=n, initial=first * cfg.chunk, unit="trial", desc=f"synth motor {cfg.complex}",
               disable=not progress, smoothing=0.1)
    writer = store.ChunkWriter(group, on_done=None if ray_address is None else lambda k, m: bar.update(m))
    try:
        if ray_address is None:
            # The teacher's matrices have 50-100 rows: BLAS worker threads only spin (2.5x slower on 2 cores).
            with threadpool_limits(1, user_api="blas"):
                for k in range(first, -(-n // cfg.chunk)):
                    rows = min(cfg.chunk, n - k * cfg.chunk)
                    writer.put(k, make_chunk(cfg, body, k, rows, lambda: bar.update(1), executor, index),
                               k * cfg.chunk + rows)
        else:
            from .distributed import write_chunks

            write_chunks(writer, partial(chunk_maker, cfg.to_dict(), index), first, n, cfg.chunk, ray_address, workers)
    finally:
        # On an interrupt the chunk in flight still completes (and is committed) before exiting.
        writer.close()
        bar.close()
    return Path(out)
