"""What a MuJoCo muscle can do at the current state: force affine in activation, moment arms,
and the activations its activation dynamics can reach in one step.

MuJoCo's muscle (``gaintype``/``biastype`` muscle, ``dyntype`` muscle) produces the scalar force
``f = gain(L, V) · act + bias(L)`` along its tendon, with ``gain = -F0 · FL(L) · FV(V)`` and
``bias = -F0 · FP(L)`` (negative: muscles pull). The generalized force it exerts is
``moment · f``. Both are evaluated here with MuJoCo's curves (``mju_muscleGain`` and
``mju_muscleBias``, vectorised; tested equal to them) on the state ``mj_forward`` left in
``data``, so the static optimisation of :mod:`biolab.control.static_opt` works with the forces
the simulation will apply.

Activation follows ``d act / dt = (ctrl - act) / τ`` with ``τ = τ_act (0.5 + 1.5 act)`` when
``ctrl > act`` and ``τ_deact / (0.5 + 1.5 act)`` otherwise (Millard et al. 2013, MuJoCo's
``mju_muscleDynamics``), integrated by Euler over one time step. With ``ctrl`` in [0, 1] this
bounds the activation of the next step; :func:`activation_bounds` gives those bounds and
:func:`ctrl_for_activation` the control that reaches a chosen activation.
"""

from __future__ import annotations

import weakref

import mujoco
import numpy as np

from ..errors import BiolabError


def muscle_actuators(model: mujoco.MjModel) -> np.ndarray:
    """Ids of the actuators that are MuJoCo muscles (muscle gain, bias and dynamics)."""
    muscle = int(mujoco.mjtGain.mjGAIN_MUSCLE)
    return np.flatnonzero((model.actuator_gaintype == muscle)
                          & (model.actuator_biastype == int(mujoco.mjtBias.mjBIAS_MUSCLE))
                          & (model.actuator_dyntype == int(mujoco.mjtDyn.mjDYN_MUSCLE)))


#: Each model's muscle mask, made once: the check below runs several times per 2 ms step (the
#: cannon loop's neck and limb), and remaking the mask was 8% of the loop's time.
_MUSCLE_MASKS: "weakref.WeakKeyDictionary[mujoco.MjModel, np.ndarray]" = weakref.WeakKeyDictionary()


def _check_muscles(model, actuators) -> np.ndarray:
    actuators = np.asarray(actuators, dtype=int)
    muscle = _MUSCLE_MASKS.get(model)
    if muscle is None or muscle.size != model.nu:
        muscle = np.zeros(model.nu, dtype=bool)
        muscle[muscle_actuators(model)] = True
        _MUSCLE_MASKS[model] = muscle
    inside = (actuators >= 0) & (actuators < model.nu)
    if inside.all() and muscle[actuators].all():
        return actuators
    bad = np.unique(actuators[~inside | ~muscle[np.where(inside, actuators, 0)]])
    if bad.size:
        raise BiolabError(f"actuators {bad.tolist()} are not MuJoCo muscles; pass muscle actuator ids "
                          "(biolab.control.muscle_actuators(model))")
    return actuators


def force_affine(model: mujoco.MjModel, data: mujoco.MjData, actuators) -> tuple[np.ndarray, np.ndarray]:
    """Per muscle ``(gain, bias)`` with tendon force ``gain · act + bias`` at the current state.

    MuJoCo's ``mju_muscleGain`` and ``mju_muscleBias`` (its piecewise-quadratic length and
    velocity curves, ``engine_util_misc.c``) evaluated for all muscles at once in numpy: a loop
    of the two calls per muscle cost 0.65 ms per command for the neck's 72 muscles. Equal to
    MuJoCo's own functions to 1e-13, relative (``tests/test_teacher.py``).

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
    length, velocity = data.actuator_length[actuators], data.actuator_velocity[actuators]
    lrange, acc0 = model.actuator_lengthrange[actuators], model.actuator_acc0[actuators]
    g, b = model.actuator_gainprm[actuators], model.actuator_biasprm[actuators]
    L, L0 = _normalized_length(length, lrange, g)
    V = velocity / np.maximum(mujoco.mjMINVAL, L0 * g[:, 6])
    gain = -_peak_force(g, acc0) * _length_curve(L, g[:, 4], g[:, 5]) * _velocity_curve(V, g[:, 8])
    return gain, _passive_force(_normalized_length(length, lrange, b)[0], b, acc0)


def _peak_force(prm: np.ndarray, acc0: np.ndarray) -> np.ndarray:
    """F0, or ``scale / acc0`` where the force parameter is negative (MuJoCo's automatic force)."""
    return np.where(prm[:, 2] < 0, prm[:, 3] / np.maximum(mujoco.mjMINVAL, acc0), prm[:, 2])


def _normalized_length(length, lrange, prm) -> tuple[np.ndarray, np.ndarray]:
    """Length in optimal lengths (the operating range ``prm[:2]`` mapped onto the length range)
    and the optimal length L0."""
    L0 = (lrange[:, 1] - lrange[:, 0]) / np.maximum(mujoco.mjMINVAL, prm[:, 1] - prm[:, 0])
    return prm[:, 0] + (length - lrange[:, 0]) / np.maximum(mujoco.mjMINVAL, L0), L0


def _length_curve(L, lmin, lmax) -> np.ndarray:
    """Active force-length curve: four half-quadratics, 1 at L = 1, 0 outside [lmin, lmax]."""
    a, b = 0.5 * (lmin + 1), 0.5 * (1 + lmax)
    tiny = mujoco.mjMINVAL
    x1 = (L - lmin) / np.maximum(tiny, a - lmin)
    x2 = (1 - L) / np.maximum(tiny, 1 - a)
    x3 = (L - 1) / np.maximum(tiny, b - 1)
    x4 = (lmax - L) / np.maximum(tiny, lmax - b)
    # nested where, not np.select: the same pieces at a fifth of the overhead on 50-100 muscles
    curve = np.where(L <= a, 0.5 * x1 * x1, np.where(L <= 1, 1 - 0.5 * x2 * x2,
                                                      np.where(L <= b, 1 - 0.5 * x3 * x3, 0.5 * x4 * x4)))
    return np.where((lmin <= L) & (L <= lmax), curve, 0.0)


def _velocity_curve(V, fvmax) -> np.ndarray:
    """Force-velocity curve: 0 at the shortening limit V = -1, 1 at rest, ``fvmax`` lengthening."""
    y = fvmax - 1
    return np.where(V <= -1, 0.0, np.where(V <= 0, (V + 1) * (V + 1), np.where(
        V <= y, fvmax - (y - V) * (y - V) / np.maximum(mujoco.mjMINVAL, y), fvmax)))


def _passive_force(L, prm, acc0) -> np.ndarray:
    """Passive force (≤ 0): a half-quadratic from L = 1 to (1 + lmax) / 2, linear beyond."""
    b = 0.5 * (1 + prm[:, 5])
    x_quad = (L - 1) / np.maximum(mujoco.mjMINVAL, b - 1)
    x_lin = (L - b) / np.maximum(mujoco.mjMINVAL, b - 1)
    shape = np.where(L <= 1, 0.0, np.where(L <= b, 0.5 * x_quad * x_quad, 0.5 + x_lin))
    return -_peak_force(prm, acc0) * prm[:, 7] * shape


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
