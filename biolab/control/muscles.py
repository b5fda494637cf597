"""What a MuJoCo muscle can do at the current state: force affine in activation, moment arms,
and the activations its activation dynamics can reach in one step.

MuJoCo's muscle (``gaintype``/``biastype`` muscle, ``dyntype`` muscle) produces the scalar force
``f = gain(L, V) · act + bias(L)`` along its tendon, with ``gain = -F0 · FL(L) · FV(V)`` and
``bias = -F0 · FP(L)`` (negative: muscles pull). The generalized force it exerts is
``moment · f``. Both are evaluated here with MuJoCo's own ``mju_muscleGain`` and
``mju_muscleBias`` on the state ``mj_forward`` left in ``data``, so the static optimisation of
:mod:`biolab.control.static_opt` works with exactly the forces the simulation will apply.

Activation follows ``d act / dt = (ctrl - act) / τ`` with ``τ = τ_act (0.5 + 1.5 act)`` when
``ctrl > act`` and ``τ_deact / (0.5 + 1.5 act)`` otherwise (Millard et al. 2013, MuJoCo's
``mju_muscleDynamics``), integrated by Euler over one time step. With ``ctrl`` in [0, 1] this
bounds the activation of the next step; :func:`activation_bounds` gives those bounds and
:func:`ctrl_for_activation` the control that reaches a chosen activation.
"""

from __future__ import annotations

import mujoco
import numpy as np

from ..errors import BiolabError


def muscle_actuators(model: mujoco.MjModel) -> np.ndarray:
    """Ids of the actuators that are MuJoCo muscles (muscle gain, bias and dynamics)."""
    muscle = int(mujoco.mjtGain.mjGAIN_MUSCLE)
    return np.flatnonzero((model.actuator_gaintype == muscle)
                          & (model.actuator_biastype == int(mujoco.mjtBias.mjBIAS_MUSCLE))
                          & (model.actuator_dyntype == int(mujoco.mjtDyn.mjDYN_MUSCLE)))


def _check_muscles(model, actuators) -> np.ndarray:
    actuators = np.asarray(actuators, dtype=int)
    # A mask, not setdiff1d: this runs three times per control step.
    muscle = np.zeros(model.nu, dtype=bool)
    muscle[muscle_actuators(model)] = True
    inside = (actuators >= 0) & (actuators < model.nu)
    bad = np.unique(actuators[~inside | ~muscle[np.where(inside, actuators, 0)]])
    if bad.size:
        raise BiolabError(f"actuators {bad.tolist()} are not MuJoCo muscles; pass muscle actuator ids "
                          "(biolab.control.muscle_actuators(model))")
    return actuators


def force_affine(model: mujoco.MjModel, data: mujoco.MjData, actuators) -> tuple[np.ndarray, np.ndarray]:
    """Per muscle ``(gain, bias)`` with tendon force ``gain · act + bias`` at the current state.

    Parameters
    ----------
    model, data
        The model and a state on which ``mj_forward`` (or a step) has run.
    actuators
        Muscle actuator ids.

    Returns
    -------
    gain, bias : numpy.ndarray
        Newtons per unit activation and newtons; both ≤ 0 (muscles pull).
    """
    actuators = _check_muscles(model, actuators)
    gain = np.empty(actuators.size)
    bias = np.empty(actuators.size)
    for k, i in enumerate(actuators):
        length, velocity = data.actuator_length[i], data.actuator_velocity[i]
        lrange, acc0 = model.actuator_lengthrange[i], model.actuator_acc0[i]
        gain[k] = mujoco.mju_muscleGain(length, velocity, lrange, acc0, model.actuator_gainprm[i, :9])
        bias[k] = mujoco.mju_muscleBias(length, lrange, acc0, model.actuator_biasprm[i, :9])
    return gain, bias


def moment_matrix(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """Dense ``(nu, nv)`` actuator moment arms (MuJoCo stores them sparse)."""
    dense = np.zeros((model.nu, model.nv))
    mujoco.mju_sparse2dense(dense, data.actuator_moment, data.moment_rownnz, data.moment_rowadr,
                            data.moment_colind)
    return dense


def _time_constants(model, data, actuators) -> tuple[np.ndarray, np.ndarray]:
    act = data.act[model.actuator_actadr[actuators]]
    prm = model.actuator_dynprm[actuators]
    scale = 0.5 + 1.5 * act
    return prm[:, 0] * scale, prm[:, 1] / scale


def activation_bounds(model: mujoco.MjModel, data: mujoco.MjData, actuators) -> tuple[np.ndarray, np.ndarray]:
    """The lowest and highest activation each muscle can have after one time step.

    Full control (1) for the upper bound, none (0) for the lower, through the activation dynamics
    of the module docstring (MuJoCo's Euler step of ``mju_muscleDynamics``).
    """
    actuators = _check_muscles(model, actuators)
    act = data.act[model.actuator_actadr[actuators]]
    tau_act, tau_deact = _time_constants(model, data, actuators)
    dt = model.opt.timestep
    return act - dt * act / tau_deact, act + dt * (1.0 - act) / tau_act


def ctrl_for_activation(model: mujoco.MjModel, data: mujoco.MjData, actuators, target) -> np.ndarray:
    """The controls in [0, 1] that bring each muscle's activation to ``target`` in one step.

    Targets outside :func:`activation_bounds` are reached as far as the dynamics allow.
    """
    actuators = _check_muscles(model, actuators)
    act = data.act[model.actuator_actadr[actuators]]
    tau_act, tau_deact = _time_constants(model, data, actuators)
    target = np.asarray(target, dtype=float)
    tau = np.where(target > act, tau_act, tau_deact)
    return np.clip(act + (target - act) * tau / model.opt.timestep, 0.0, 1.0)
