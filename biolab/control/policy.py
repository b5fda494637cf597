"""Closed-loop reaching with any activation policy: the teacher, or the trained motor DNNs.

:class:`MotorController` runs the teacher's step pattern (``mj_step1`` → controls → ``mj_step2``)
with a *policy* that returns activation changes ``Δa``:

1. the plan (a :class:`~biolab.control.MinimumJerk` path from the effector's start to the target)
   gives the reference ``(x_ref, v_ref, a_ref)`` of this step;
2. the policy gives ``Δa``; the next activation ``a + Δa`` is clipped to what activation dynamics
   reach in one step (:func:`~biolab.control.activation_bounds`) and to [0, 1];
3. the controls that reach it are set (:func:`~biolab.control.ctrl_for_activation`).

:class:`TeacherPolicy` is the teacher in this form (its ``Δa`` is its static optimisation's
activation minus the current one), so the controller with it retraces the teacher exactly;
:class:`DesiredPolicy` executes the teacher's desired activations, the DNNs' labels;
:class:`NetworkPolicy` runs the voluntary DNN, plus the reflex DNN once the plan has ended and the
complex holds the target; :class:`CoordinationPolicy` computes the teacher's demand (task law,
projection, inverse dynamics) and lets the coordination DNN choose the activations that meet it,
in place of the static optimisation.
"""

from __future__ import annotations

import mujoco
import numpy as np

from ..errors import BiolabError, check_range
from .evaluate import REACH_DURATION_S
from .features import MotorFeatures
from .muscles import activation_bounds, ctrl_for_activation
from .teacher import TASK_OMEGA, MinimumJerk, Teacher


#: Co-contraction of the motor DNNs' teacher: the activation its effort term pulls towards.
#: The DNNs learn the teacher's *desired* activations, which the controller can only approach
#: at the rate of activation dynamics. Under least effort (0) most muscles are wanted at 0 and
#: released slowly (deactivation 40 ms and slower at low activation), and the teacher's own
#: desired activations, executed that way, end 5 cm (median) off 10 left-arm targets where the
#: teacher ends 0.4 cm off; with a floor of 0.15-0.25 the muscles stay in the fast range of their
#: dynamics, stiffer and damped by their force-velocity curve, and end 1.0-1.4 cm off (docs/motor_networks.md).
MOTOR_TONE = 0.25
#: Bandwidth ω (rad/s) of the task law whose demand the coordination DNN meets (the teacher's
#: :data:`~biolab.control.teacher.TASK_OMEGA` is 10). The network is trained on the teacher's
#: demands but its activations trail the teacher's, and with the teacher's law the hand is still
#: closing in at 1 s (left arm, log loss, 20 unseen targets: 7.0, 5.1 and 3.9 cm median at 0.6,
#: 0.8 and 1.0 s); a stiffer law pulls harder on the lag. Measured at 1 s on the same targets:
#: ω 10 / 14 / 20 / 25 / 30 / 40 → 3.9 / 2.4 / 1.2 / 1.4 / 1.4 / 1.0 cm median, 95th percentile
#: 9.2 / 11.7 / 4.8 / 5.7 / 4.6 / 25.5 (at 40 some reaches oscillate); integral action instead
#: (the reference shifted by the integrated error) made it worse at every gain. The foot gains
#: as much (right leg, 20 targets: 1.0 cm median at 10, 0.3 cm at 20; 95th percentile 6.9 and
#: 2.8). The right arm and the left leg, mirrors of the limbs measured, take it unmeasured.
COORDINATION_OMEGA = 20.0
#: The same for the neck's coordination DNN (:class:`~biolab.control.HeadController`'s
#: ``coordination_omega``; its teacher's :data:`~biolab.control.head.HEAD_OMEGA` is 10). The head
#: lags as the hand does, more: on the first 20 gaze directions of ``head_turn_trials(seed=0)``
#: (1,024 trials, log loss), error 0.5 s after the start at ω 10 / 15 / 20 / 25 / 30 / 35 / 40 / 50:
#: median 2.81 / 1.58 / 0.94 / 0.82 / 0.39 / 0.56 / 0.38 / 0.20°, within 2° 40 / 60 / 70 / 85 / 80
#: / 90 / 90 / 90% (the teacher 0.08°, 85%); the 95th percentile stays 3-4° from 25 on.
NECK_COORDINATION_OMEGA = 40.0


def motor_teacher(body, group: str, warm_start: bool = False, omega: float = TASK_OMEGA) -> Teacher:
    """The teacher of the motor DNNs: posture law towards the model's reference posture, effort
    about a co-contraction floor (:data:`MOTOR_TONE`).

    (:func:`~biolab.control.reach_trials` pulls towards each trial's start posture instead; the
    DNNs cannot see the start posture, so their teacher's must be a fixed one.) ``warm_start``
    and ``omega`` (the task law's bandwidth) as :class:`~biolab.control.Teacher`'s, for a teacher
    stepped along trajectories.
    """
    g = body.group(group)
    return Teacher(body.model, g.actuators, g.joints, g.end_effector_site, rest_activation=MOTOR_TONE,
                   warm_start=warm_start, omega=omega)


def check_motor_model(model, features: MotorFeatures, complex: str, kind: str = "coordination",
                      who: str = "the head's network"):
    """``model`` if it is a ``complex`` ``kind`` DNN (coordination, voluntary or reflex) whose inputs
    are ``features``' (one line otherwise: ``who`` must be …)."""
    from ..train.model_file import trained_for

    part, trained = trained_for(model)
    hint = f"give the {kind}/model.pt of `biolab train motor` on `biolab synth motor --complex {complex}` data"
    if part != kind or trained != complex:
        raise BiolabError(f"{who} must be a {complex} {kind} DNN, not a {trained or '?'} {part or 'model'}; {hint}")
    inputs = {"coordination": lambda: features.coordination_inputs(model.pace is not None),
              "voluntary": lambda: features.voluntary_inputs, "reflex": lambda: features.reflex_size}[kind]()
    if model.in_mean.shape[0] != inputs:
        raise BiolabError(f"the {complex} {kind} DNN takes {model.in_mean.shape[0]} inputs, this body's {complex} "
                          f"{inputs} (another body or muscle resolution?); {hint}")
    trained_muscles = model.meta.get("dataset_attrs", {}).get("muscles")
    names = [mujoco.mj_id2name(features.model, mujoco.mjtObj.mjOBJ_ACTUATOR, int(a)) for a in features.actuators]
    if trained_muscles is not None and list(trained_muscles) != names:
        from itertools import zip_longest

        other = next(f"{a} where this body has {b}" for a, b in zip_longest(trained_muscles, names) if a != b)
        raise BiolabError(f"the {complex} {kind} DNN was trained on another body's {complex} muscles ({other}); {hint}")
    return model


class TeacherPolicy:
    """The teacher as a policy: ``Δa`` = its activations for the next step minus the current ones."""

    def __init__(self, teacher: Teacher):
        self.teacher = teacher
        self.last = None     # the last Command (residuals, effort)

    def reset(self) -> None:
        self.last = None

    def __call__(self, controller: "MotorController", data: mujoco.MjData, reference) -> np.ndarray:
        self.last = self.teacher.command(data, *reference)
        return self.last.solution.activation - data.act[controller.features.actadr]


class DesiredPolicy:
    """The teacher's *desired* activations executed as the DNNs' are: the labels' own ceiling.

    The motor DNNs learn ``Command.desired`` and the controller approaches their output at the
    rate of activation dynamics; this policy hands the controller the labels themselves, so it is
    what a voluntary DNN that imitated its labels exactly would do (``biolab eval motor`` runs
    it beside the DNNs and the teacher).
    """

    def __init__(self, teacher: Teacher):
        self.teacher = teacher

    def reset(self) -> None:
        pass

    def __call__(self, controller: "MotorController", data: mujoco.MjData, reference) -> np.ndarray:
        return self.teacher.command(data, *reference, desired=True).desired - data.act[controller.features.actadr]


class NetworkPolicy:
    """The trained voluntary DNN, plus the reflex DNN while holding (module docstring).

    The voluntary DNN gives the next activations, the reflex an adjustment to add
    (:mod:`biolab.control.features`); ``Δa`` is their sum minus the current activations.

    Parameters
    ----------
    voluntary, reflex
        Loaded models (:func:`biolab.train.load_model`) taking raw inputs; ``reflex`` optional.
        A reflex adjusts the voluntary DNN it was trained beside: one trained beside another
        (its recorded ``base_model_digest``, or for older files the digest of its recorded
        ``base_model`` file where that still exists) is refused.
    """

    def __init__(self, voluntary, reflex=None):
        from ..nets.single import single_sample

        if reflex is not None:
            _check_pair(voluntary, reflex)
        self.voluntary, self.reflex = voluntary, reflex
        # one state at a time, every few ms: numpy, not torch's dispatch (biolab.nets.single)
        self._voluntary = single_sample(voluntary)
        self._reflex = None if reflex is None else single_sample(reflex)

    def reset(self) -> None:
        pass

    def __call__(self, controller: "MotorController", data: mujoco.MjData, reference) -> np.ndarray:
        f = controller.features
        return self.activations(f, data, reference, controller.held) - data.act[f.actadr]

    def activations(self, features: MotorFeatures, data: mujoco.MjData, reference, held=None) -> np.ndarray:
        """The desired activations for ``reference`` (the plan's ``(x, v, a)`` now): the voluntary
        DNN's, plus the reflex's once ``held`` (the muscle lengths latched when the plan ended)."""
        f = features
        a = self._voluntary(f.voluntary(data, reference)[:f.voluntary_inputs])
        if self._reflex is not None and held is not None:
            a = a + self._reflex(f.reflex(data, held))
        return a


def _check_pair(voluntary, reflex) -> None:
    """Refuse, in one line, a reflex trained beside another voluntary DNN (:class:`NetworkPolicy`)."""
    from pathlib import Path

    config = getattr(reflex, "meta", {}).get("config", {})
    want, path = config.get("base_model_digest"), config.get("base_model")
    if want is None and path is not None and Path(path).is_file():
        from ..train import load_model

        want = load_model(path).digest
    if want is not None and getattr(voluntary, "digest", want) != want:
        raise BiolabError(f"this reflex DNN was trained beside another voluntary DNN (weights {want}, "
                          f"recorded file {path}), not the one given (weights {voluntary.digest}); "
                          "give each reflex the voluntary model its run trained it with")


class CoordinationPolicy:
    """The coordination DNN in place of the teacher's static optimisation (:mod:`biolab.train.motor`).

    Each step computes the teacher's stages 1-3 (:meth:`~biolab.control.Teacher.demand`: the
    torque the muscles must add) and feeds the state and that torque to the network, whose
    activations are the desired ones; the controller approaches them as fast as activation
    dynamics allow, as it does the voluntary DNN's. A paced network (``model.pace``) also reads
    the current activations and gives the next step's, within that reach already.

    Parameters
    ----------
    model
        A loaded coordination model (:func:`biolab.train.load_model`).
    teacher
        The teacher whose demand it meets (:func:`motor_teacher` of the complex).
    omega
        The task law's bandwidth for that demand (rad/s; :data:`COORDINATION_OMEGA`, which says
        why it is stiffer than the teacher's own).
    """

    def __init__(self, model, teacher: Teacher, omega: float = COORDINATION_OMEGA):
        from ..nets.single import single_sample

        self.model, self.teacher, self._model = model, teacher, single_sample(model)
        self.omega = check_range("CoordinationPolicy", "omega", omega, 0, None)
        self.last = None     # the last Demand

    def reset(self) -> None:
        self.last = None

    def __call__(self, controller: "MotorController", data: mujoco.MjData, reference) -> np.ndarray:
        f = controller.features
        self.last = self.teacher.demand(data, *reference, omega=self.omega)
        a = self._model(f.coordination(data, self.last.torque, self.model.pace is not None))
        return a - data.act[f.actadr]


class MotorController:
    """Drives one complex to a target with a policy, one MuJoCo step at a time.

    Parameters
    ----------
    model
        The MuJoCo model.
    features
        The complex (:class:`~biolab.control.features.MotorFeatures`).
    policy
        ``policy(controller, data, reference) → Δa`` (:class:`TeacherPolicy`, :class:`NetworkPolicy`).
    duration
        Seconds of the minimum-jerk plan.
    """

    def __init__(self, model: mujoco.MjModel, features: MotorFeatures, policy, duration: float = REACH_DURATION_S):
        self.model, self.features, self.policy, self.duration = model, features, policy, float(duration)
        self.plan, self.start_time, self.held = None, 0.0, None

    def reset(self, data: mujoco.MjData, target) -> None:
        """Plan a reach from the effector's current position to ``target`` (m, world frame)."""
        mujoco.mj_forward(self.model, data)
        self.follow(data, MinimumJerk(data.site_xpos[self.features.site].copy(), target, self.duration).at)

    def follow(self, data: mujoco.MjData, plan) -> None:
        """Follow ``plan(t) → (x_ref, v_ref, a_ref)`` from now on, ``t`` the seconds since now:
        a reach's :class:`~biolab.control.MinimumJerk` path, or a head turn
        (:meth:`~biolab.control.HeadController.reference`, orientations)."""
        self.plan, self.start_time, self.held = plan, data.time, None
        self.policy.reset()

    def step(self, data: mujoco.MjData) -> np.ndarray:
        """One control step; returns the activations commanded for the next step."""
        m, f = self.model, self.features
        mujoco.mj_step1(m, data)
        t = data.time - self.start_time
        if self.held is None and t >= self.duration - 1e-9:
            self.held = f.lengths(data)
        delta = self.policy(self, data, self.plan(t))
        lower, upper = activation_bounds(m, data, f.actuators)
        target = np.clip(data.act[f.actadr] + delta, np.maximum(lower, 0.0), np.minimum(np.maximum(upper, lower), 1.0))
        data.ctrl[f.actuators] = ctrl_for_activation(m, data, f.actuators, target)
        mujoco.mj_step2(m, data)
        return target
