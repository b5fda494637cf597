"""The teacher: muscle controls that move one neuromuscular complex towards a target.

Per control step (MuJoCo's ``mj_step1`` → control → ``mj_step2`` pattern):

1. **Task space.** The end effector's error (a hand or foot position, or a head orientation)
   gives a desired task acceleration by a critically damped PD law, ``ẍ* = ω² e − 2ω ẋ``.
2. **Joint space.** The joint accelerations closest, in the kinetic metric, to a posture law
   (stiffness and damping towards a rest posture) that meet the task (``J q̈ + J̇ q̇ = ẍ*``) and
   the model's equality constraints (``J_eq q̈ = a_ref``: myo_sim's shoulder rhythm, the knee)
   and do not push into a joint limit already reached: Gauss's principle, which for the task
   alone is the dynamically consistent inverse of Khatib 1987 with the posture in its null space.
3. **Inverse dynamics.** ``τ = M q̈ + c − τ_passive`` on the complex's degrees of freedom, the
   rigid-body balance of ``mj_inverse`` with the constraint forces left as unknowns.
4. **Static optimisation** (:mod:`biolab.control.static_opt`): least-effort activations within
   what activation dynamics can reach this step, with free equality-constraint forces.
5. **Activation dynamics** inverted (:func:`biolab.control.muscles.ctrl_for_activation`): the
   controls that reach those activations at the next step.

MuJoCo applies this step's force with the activation already reached (``actearly`` off), so the
teacher's activations act one time step (2 ms) later than computed: documented, and small against
the 10-40 ms activation time constants.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import mujoco
import numpy as np

from ..errors import BiolabError
from .muscles import activation_bounds, ctrl_for_activation, force_affine, moment_matrix
from .static_opt import EFFORT_WEIGHT, Solution, solve_activations

#: Defaults in one place: task bandwidth ω (rad/s), posture stiffness and damping (1/s², 1/s),
#: relative damping of the constraint projection.
TASK_OMEGA = 10.0
POSTURE_KP = 25.0
POSTURE_KD = 10.0
JACOBIAN_DAMPING = 1e-4


@dataclass(frozen=True)
class Command:
    """One teacher step: the controls and how well they meet the dynamics.

    Attributes
    ----------
    ctrl : numpy.ndarray
        Controls of the complex's muscles, in [0, 1].
    solution : Solution
        The static optimisation (activations, constraint forces, torque and residual).
    qacc : numpy.ndarray
        Desired accelerations of the complex's degrees of freedom.
    error : numpy.ndarray
        The task error (m for positions, rad about each axis for orientations).
    desired : numpy.ndarray or None
        With ``command(..., desired=True)``: the activations the same static optimisation gives
        with bounds [0, 1] instead of the one-step reach of activation dynamics. Unlike
        ``solution.activation``, which a rate limit often pins to the current activation (a
        record of the past), it is a function of the state and the task alone (the problem is
        strictly convex): what the motor DNNs learn.
    demand : Demand or None
        The problem this step solved (:meth:`Teacher.demand`), for callers that record it.
    """

    ctrl: np.ndarray
    solution: Solution
    qacc: np.ndarray
    error: np.ndarray
    desired: np.ndarray | None = None
    demand: "Demand | None" = None


@dataclass(frozen=True)
class Demand:
    """What one complex's muscles must produce at one state: the static optimisation's problem.

    Stages 1-3 of the teacher (:meth:`Teacher.demand`); :meth:`Teacher.command` solves it. It is
    also what a network that replaces the static optimisation needs: ``torque`` is computed (task
    law, projection, inverse dynamics) and :meth:`residual_factor` scores any activations the way
    the static optimisation does.

    Attributes
    ----------
    torque : numpy.ndarray
        ``(d,)`` generalized forces the activations must produce, ``τ`` of the inverse dynamics
        minus what the muscles' passive forces already give (N·m or N).
    effect : numpy.ndarray
        ``(m, d)`` generalized force per unit activation of each muscle (moment arm × gain).
    constraints : numpy.ndarray
        ``(c, d)`` Jacobian of the equality constraints within the complex (free forces).
    limits : numpy.ndarray
        ``(l, d)`` Jacobian of the joint limits the motion presses against (forces ≥ 0).
    inertia : numpy.ndarray
        ``(d, d)`` the complex's joint-space inertia; the residual is weighted by its inverse.
    weight : numpy.ndarray
        ``(d, d)`` ``L⁻¹`` with ``inertia = L Lᵀ`` (Cholesky): the residual's weight,
        ``‖L⁻¹ r‖² = rᵀ inertia⁻¹ r``, factored once per state.
    lower, upper : numpy.ndarray
        ``(m,)`` the activations activation dynamics can reach in one step.
    qacc, error : numpy.ndarray
        The desired accelerations and the task error (:class:`Command`).
    jacobian : numpy.ndarray
        ``(3, d)`` the task's Jacobian on the complex's DOFs (the effector's point or rotation).
    """

    torque: np.ndarray
    effect: np.ndarray
    constraints: np.ndarray
    limits: np.ndarray
    inertia: np.ndarray
    weight: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    qacc: np.ndarray
    error: np.ndarray
    jacobian: np.ndarray

    def residual_factor(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(C, d, B)`` with ``min_{μ ≥ 0} ‖C a − d + B μ‖²`` the static optimisation's residual
        term for activations ``a``.

        The residual ``r = effectᵀ a + Rᵀ λ + Gᵀ μ − torque`` is weighted as :meth:`Teacher.command`
        weighs it, ``‖L⁻¹ r‖²`` with ``inertia = L Lᵀ``, and minimised over the free forces ``λ``
        along the rows ``R`` of ``constraints`` and the one-sided forces ``μ ≥ 0`` along the rows
        ``G`` of ``limits``. The free forces are eliminated exactly: with ``N`` an orthonormal basis of
        what ``L⁻¹ Rᵀ`` does not span, ``C = Nᵀ L⁻¹ effectᵀ``, ``d = Nᵀ L⁻¹ torque`` and
        ``B = Nᵀ L⁻¹ Gᵀ``, padded with zero rows to ``(dofs, muscles)``, ``(dofs,)`` and
        ``(dofs, dofs)`` (one column per limit pressed, zero columns after them). So at the
        static optimisation's own activations this is its own residual. The limit forces stay
        one-sided: free in sign, they would let activations that pull a joint off its limit score
        as well as those that press it there, and 81% of a leg's recorded steps press at least
        one limit. The forces are exact, not damped: a light phantom body's row has a huge
        inverse inertia, and relative damping of it changed this residual five-fold on myo_sim's
        arm.
        """
        dofs, N = self.weight.shape[0], self._free
        T = np.vstack([N.T, np.zeros((dofs - N.shape[1], dofs))]) @ self.weight
        B = np.zeros((dofs, dofs))
        B[:, :self.limits.shape[0]] = T @ self.limits.T
        return T @ self.effect.T, T @ self.torque, B

    def solution_for(self, activation: np.ndarray, effort_weight: float = EFFORT_WEIGHT) -> Solution:
        """How well ``activation`` meets this demand: the :class:`Solution` with the free constraint
        forces and the one-sided limit forces that best complete it, in the static optimisation's
        metric (the optimisation with its activations fixed). For activations a network chose, its
        ``relative_residual`` compares with the teacher's own."""
        a = np.asarray(activation, dtype=float)
        if not self.constraints.shape[0] and not self.limits.shape[0]:     # nothing to complete it: no solve
            return Solution(a, np.zeros(0), self.torque, self.effect.T @ a - self.torque)
        return solve_activations(self.effect, self.torque, a, a, self.constraints, effort_weight,
                                 J_limit=self.limits, residual_weight=self.weight)

    @cached_property
    def _free(self) -> np.ndarray:
        """``N``: an orthonormal basis of what ``L⁻¹ Rᵀ`` does not span (:meth:`residual_factor`)."""
        E = self.weight @ self.constraints.T
        if not E.shape[1]:
            return np.eye(self.weight.shape[0])
        U, sv, _ = np.linalg.svd(E)
        rank = int(np.sum(sv > 1e-10 * sv[0])) if sv[0] > 0 else 0
        return U[:, rank:]

    def task_factor(self) -> np.ndarray:
        """``(3, dofs)`` ``H``: the task's share of a :meth:`residual_factor` residual.

        For the residual ``s = C a − d + B μ`` the effector's acceleration error is ``P s`` with
        ``P = J L⁻ᵀ N`` (zero columns for the padding): the torque error moves the complex by
        ``M⁻¹`` with the equality forces taking their share. ``H = (P Pᵀ)^(-1/2) P`` weighs it
        by the task's own inertia ``Λ = (J M⁻¹ Jᵀ)⁻¹`` (constrained): its rows are orthonormal,
        so ``‖H s‖² ≤ ‖s‖²`` is the part of the residual the effector feels, in the residual's
        units. The static optimisation puts almost none of its residual there (it could: the
        muscles can move the hand as asked), a network trained on ``‖s‖²`` alone need not
        (docs/motor_networks.md).
        """
        N = self._free
        P = np.zeros((3, self.weight.shape[0]))
        P[:, :N.shape[1]] = self.jacobian @ self.weight.T @ N
        vals, vecs = np.linalg.eigh(P @ P.T)
        return (vecs / np.sqrt(np.maximum(vals, 1e-12 * vals.max()))) @ vecs.T @ P


class MinimumJerk:
    """The minimum-jerk path from ``start`` to ``goal`` in ``duration`` seconds (Flash & Hogan 1985).

    From rest, ``x(t) = x0 + (x1 - x0)(10 s³ - 15 s⁴ + 6 s⁵)``, ``s = t / duration`` clipped to
    [0, 1]: the smooth, bell-shaped-velocity reach of human arm movements, and a reference the
    teacher can follow without demanding accelerations the muscles cannot produce.

    A path may also start in motion (``velocity``, ``acceleration``): the quintic of least jerk
    from that state to rest at the goal, the model of a reach whose target jumps mid-flight
    (Hoff & Arbib 1993). Re-planning from a path's own state at the moment of the jump keeps
    position, velocity and acceleration continuous; re-planning from rest would stop the hand
    at every new estimate of a moving target.
    """

    def __init__(self, start, goal, duration: float, velocity=None, acceleration=None):
        self.start = np.asarray(start, dtype=float)
        self.goal = np.asarray(goal, dtype=float)
        if not duration > 0:
            raise BiolabError(f"duration={duration} must be positive seconds")
        self.duration = T = float(duration)
        v0 = np.zeros_like(self.start) if velocity is None else np.asarray(velocity, dtype=float)
        a0 = np.zeros_like(self.start) if acceleration is None else np.asarray(acceleration, dtype=float)
        d = self.goal - self.start
        # x(t) = Σ c_k t^k with x, ẋ, ẍ given at 0 and (goal, 0, 0) at T
        self._coef = np.stack([self.start, v0, a0 / 2,
                               (20 * d - 12 * v0 * T - 3 * a0 * T ** 2) / (2 * T ** 3),
                               (-30 * d + 16 * v0 * T + 3 * a0 * T ** 2) / (2 * T ** 4),
                               (12 * d - 6 * v0 * T - a0 * T ** 2) / (2 * T ** 5)])

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity and acceleration of the path at time ``t`` (s) after its start
        (its start state before 0, the goal at rest after ``duration``)."""
        if t >= self.duration:
            return self.goal.copy(), np.zeros_like(self.goal), np.zeros_like(self.goal)
        t = max(float(t), 0.0)
        c = self._coef
        p = c[0] + t * (c[1] + t * (c[2] + t * (c[3] + t * (c[4] + t * c[5]))))
        v = c[1] + t * (2 * c[2] + t * (3 * c[3] + t * (4 * c[4] + t * 5 * c[5])))
        a = 2 * c[2] + t * (6 * c[3] + t * (12 * c[4] + t * 20 * c[5]))
        return p, v, a


def cross3(a, b) -> np.ndarray:
    """``np.cross`` of two 3-vectors, the same products and differences, without its axis
    handling: called a few times a vision frame in the cannon loop, where ``np.cross`` cost 50 µs
    a call on a busy host."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def look_rotation(direction, forward_local=(1.0, 0.0, 0.0), up_local=(0.0, 0.0, 1.0),
                  up_world=(0.0, 0.0, 1.0)) -> np.ndarray:
    """The world rotation of a frame whose local ``forward_local`` axis points along
    ``direction`` and whose ``up_local`` axis is as close to ``up_world`` as that allows (no roll):
    the orientation target of a head that looks along ``direction`` and stays upright.
    """
    def frame(f, u, what):
        f = np.asarray(f, dtype=float)
        u = np.asarray(u, dtype=float)
        if f.shape != (3,) or u.shape != (3,) or not (np.isfinite(f).all() and np.isfinite(u).all()) \
                or np.linalg.norm(cross3(f, u)) < 1e-9:
            raise BiolabError(f"{what}: forward and up must be finite, non-zero and not parallel 3-vectors")
        f = f / np.linalg.norm(f)
        side = cross3(u, f)
        side /= np.linalg.norm(side)
        return np.stack([f, cross3(f, side), side], axis=1)

    return frame(direction, up_world, "look_rotation target") @ frame(forward_local, up_local, "look_rotation axes").T


def _project(qacc0, Minv, rows, rhs) -> np.ndarray:
    """The accelerations closest to ``qacc0`` in the kinetic metric that meet ``rows q̈ = rhs``.

    Gauss's principle of least constraint; damped, so conflicting rows (a target beyond a joint
    limit) meet in the least-squares sense instead of blowing up.
    """
    S = rows @ Minv @ rows.T
    # Per-row (Levenberg-Marquardt) damping: rows of light phantom bodies have huge S_ii and
    # must not drown the task's rows.
    S[np.diag_indices_from(S)] *= 1.0 + JACOBIAN_DAMPING
    return qacc0 + Minv @ rows.T @ np.linalg.solve(S, rhs - rows @ qacc0)


def _dofs_of(model: mujoco.MjModel, joints) -> np.ndarray:
    dofs = []
    for j in np.asarray(joints, dtype=int):
        width = {int(mujoco.mjtJoint.mjJNT_FREE): 6, int(mujoco.mjtJoint.mjJNT_BALL): 3}.get(int(model.jnt_type[j]), 1)
        dofs.extend(range(model.jnt_dofadr[j], model.jnt_dofadr[j] + width))
    return np.asarray(dofs, dtype=int)


def rotation_error(current: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Rotation vector (world frame, rad) that turns orientation ``current`` into ``target`` (3×3)."""
    q_cur, q_tgt, err = np.empty(4), np.empty(4), np.empty(3)
    mujoco.mju_mat2Quat(q_cur, current.reshape(-1))
    mujoco.mju_mat2Quat(q_tgt, target.reshape(-1))
    mujoco.mju_subQuat(err, q_tgt, q_cur)        # in the current (local) frame
    return current @ err


class Teacher:
    """Computes muscle controls that drive one complex's end effector to a target.

    Parameters
    ----------
    model
        The MuJoCo model.
    actuators
        The complex's muscle actuator ids.
    joints
        The complex's joint ids (its degrees of freedom; everything else is held by the rest of
        the body or immobilised).
    effector
        Site name (or id) whose position (``task="position"``) or frame
        (``task="orientation"``) is controlled.
    task
        ``"position"``: targets are 3D points (m). ``"orientation"``: targets are 3×3 world
        rotations of the effector's frame (see :func:`look_rotation`).
    omega
        Task bandwidth ω (rad/s); the error decays as ``(1 + ωt) e^{-ωt}``.
    rest
        Rest posture of the complex's joints (qpos values) for the null-space term; default the
        model's reference posture ``qpos0``.
    effort_weight
        Weight of the squared activations in the static optimisation.
    rest_activation
        Activation the effort term pulls towards: 0 for least effort, a floor for co-contraction
        (the neck needs one to balance the head stably, see :meth:`biolab.body.Body.neck_tone`).
    warm_start
        Start each step's static optimisation from the previous step's solution (same optimum,
        a fraction of the cost; :mod:`biolab.control.static_opt`). For a teacher stepped along
        one trajectory; a teacher queried at unrelated states gains nothing from it.
    """

    def __init__(self, model: mujoco.MjModel, actuators, joints, effector, task: str = "position",
                 omega: float = TASK_OMEGA, rest=None, effort_weight: float = EFFORT_WEIGHT,
                 posture_kp: float = POSTURE_KP, posture_kd: float = POSTURE_KD,
                 rest_activation: float = 0.0, warm_start: bool = False):
        if task not in ("position", "orientation"):
            raise BiolabError(f"task {task!r} must be 'position' or 'orientation'")
        self.model, self.task = model, task
        self.actuators = np.asarray(actuators, dtype=int)
        self.joints = np.asarray(joints, dtype=int)
        self.dofs = _dofs_of(model, self.joints)
        if any(int(model.jnt_type[j]) in (int(mujoco.mjtJoint.mjJNT_FREE), int(mujoco.mjtJoint.mjJNT_BALL))
               for j in self.joints):
            raise BiolabError("the teacher handles hinge and slide joints; give a complex without "
                              "free or ball joints")
        site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, effector) if isinstance(effector, str) else int(effector)
        if site < 0 or site >= model.nsite:
            raise BiolabError(f"effector {effector!r} is not a site of the model; name one of its sites")
        self.site = site
        if not np.all(model.actuator_actearly[self.actuators]):
            raise BiolabError("the teacher needs muscle forces that use this step's activation: set "
                              "model.actuator_actearly[muscles] = 1 (biolab.body.build_body does)")
        self.omega, self.effort_weight = float(omega), float(effort_weight)
        self.posture_kp, self.posture_kd = float(posture_kp), float(posture_kd)
        self.rest_activation = float(rest_activation)
        self.warm_start, self._last, self._last_free = bool(warm_start), None, None
        qadr = model.jnt_qposadr[self.joints]
        self._qadr = qadr
        self.rest = model.qpos0[qadr].copy() if rest is None else np.asarray(rest, dtype=float)

    # -- the step ---------------------------------------------------------------------------
    def step(self, data: mujoco.MjData, target, velocity=None, acceleration=None) -> Command:
        """Advance the simulation one step under the teacher's controls; returns the command.

        The arguments are those of :meth:`command`.
        """
        mujoco.mj_step1(self.model, data)
        cmd = self.command(data, target, velocity, acceleration)
        data.ctrl[self.actuators] = cmd.ctrl
        mujoco.mj_step2(self.model, data)
        return cmd

    def command(self, data: mujoco.MjData, target, velocity=None, acceleration=None,
                desired: bool = False) -> Command:
        """Controls for the state in ``data`` (after ``mj_step1`` or ``mj_forward``).

        Parameters
        ----------
        data
            The simulation state.
        target
            Where the effector should be now: a point (m) or a world rotation (3×3).
        velocity, acceleration
            The reference's task velocity and acceleration (feedforward of a planned trajectory,
            see :class:`MinimumJerk`); default zero, a fixed target.
        desired
            Also solve without the activation-dynamics bounds (``Command.desired``; twice the cost).
        """
        dem = self.demand(data, target, velocity, acceleration)

        # Only limits held (not left) can push back: complementarity of the limit forces.
        def solve(lo, hi, start=None):
            return solve_activations(dem.effect, dem.torque, lo, hi, dem.constraints, self.effort_weight,
                                     J_limit=dem.limits, residual_weight=dem.weight,
                                     rest_activation=self.rest_activation, start=start)

        sol = solve(dem.lower, dem.upper, self._last if self.warm_start else None)
        self._last = sol
        ctrl = ctrl_for_activation(self.model, data, self.actuators, sol.activation)
        free = None
        if desired:
            unbounded = solve(np.zeros_like(dem.lower), np.ones_like(dem.upper), self._last_free if self.warm_start else None)
            self._last_free, free = unbounded, unbounded.activation
        return Command(ctrl, sol, dem.qacc, dem.error, free, dem)

    def demand(self, data: mujoco.MjData, target, velocity=None, acceleration=None, *,
               omega: float | None = None) -> Demand:
        """Stages 1-3 for the state in ``data``: the static optimisation's problem (:class:`Demand`).

        The arguments are those of :meth:`command`, which solves what this returns; ``omega``
        the task law's bandwidth for this demand (default the teacher's, :data:`TASK_OMEGA`).
        """
        omega = self.omega if omega is None else float(omega)
        m, D = self.model, self.dofs
        error, jac, jac_dot = self._task(data, target)
        v_ref = np.zeros(3) if velocity is None else np.asarray(velocity, dtype=float)
        a_ref = np.zeros(3) if acceleration is None else np.asarray(acceleration, dtype=float)
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, data, M)
        M_D = M[np.ix_(D, D)]
        weight = np.linalg.inv(np.linalg.cholesky(M_D))
        Minv = weight.T @ weight
        qvel = data.qvel[D]
        xacc = a_ref + omega ** 2 * error + 2 * omega * (v_ref - jac @ qvel) - jac_dot @ qvel
        posture = self.posture_kp * (self.rest - data.qpos[self._qadr]) - self.posture_kd * qvel
        J_eq, aref, J_limit = self._constraints(data)
        rows, rhs = np.vstack([jac, J_eq]), np.concatenate([xacc, aref])
        qacc = _project(posture, Minv, rows, rhs)
        # A joint at its limit cannot accelerate into it: those limits join the constraints.
        into = J_limit[(J_limit @ qacc) < 0]
        if into.shape[0]:
            qacc = _project(posture, Minv, np.vstack([rows, into]),
                            np.concatenate([rhs, np.zeros(into.shape[0])]))
        full = np.zeros(m.nv)
        full[D] = qacc
        tau = (M @ full)[D] + data.qfrc_bias[D] - data.qfrc_passive[D]
        gain, bias = force_affine(m, data, self.actuators)
        moments = moment_matrix(m, data)[np.ix_(self.actuators, D)]
        lower, upper = activation_bounds(m, data, self.actuators)
        return Demand(tau - moments.T @ bias, moments * gain[:, None], J_eq, into, M_D, weight, lower, upper, qacc, error,
                      jac)

    # -- pieces -----------------------------------------------------------------------------
    def _task(self, data, target) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Task error, Jacobian and Jacobian rate on the complex's DOFs."""
        m, D = self.model, self.dofs
        jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        dp, dr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        point = data.site_xpos[self.site]
        mujoco.mj_jacSite(m, data, jp, jr, self.site)
        mujoco.mj_jacDot(m, data, dp, dr, point, m.site_bodyid[self.site])
        target = np.asarray(target, dtype=float)
        if self.task == "position":
            if target.shape != (3,) or not np.isfinite(target).all():
                raise BiolabError(f"a position target must be 3 finite numbers (m), got {target.tolist()}")
            return target - point, jp[:, D], dp[:, D]
        if target.shape != (3, 3) or not np.allclose(target @ target.T, np.eye(3), atol=1e-6):
            raise BiolabError("an orientation target must be a 3x3 rotation matrix; build one with "
                              "biolab.control.look_rotation(direction)")
        return rotation_error(data.site_xmat[self.site].reshape(3, 3), target), jr[:, D], dr[:, D]

    def _constraints(self, data) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Constraint rows that involve only this complex's DOFs.

        Returns the equality rows' Jacobian and reference acceleration, and the Jacobian of the
        active joint limits (one-sided forces: a limit pushes the joint back, never pulls), all
        restricted to the complex's DOFs.
        """
        m, D = self.model, self.dofs
        types = data.efc_type[:data.nefc]
        J = np.zeros((data.nefc, m.nv))
        if data.nefc:
            if mujoco.mj_isSparse(m):
                mujoco.mju_sparse2dense(J, data.efc_J, data.efc_J_rownnz, data.efc_J_rowadr,
                                        data.efc_J_colind)
            else:
                J[:] = data.efc_J[:data.nefc * m.nv].reshape(data.nefc, m.nv)
        nonzero = J != 0
        inside = np.count_nonzero(nonzero[:, D], axis=1)   # all of a row's entries on D: it is ours
        mine = (inside > 0) & (inside == np.count_nonzero(nonzero, axis=1))
        eq = mine & (types == int(mujoco.mjtConstraint.mjCNSTR_EQUALITY))
        limit = mine & (types == int(mujoco.mjtConstraint.mjCNSTR_LIMIT_JOINT))
        return J[eq][:, D], data.efc_aref[:data.nefc][eq], J[limit][:, D]
