"""Head turning by the neck muscles: a gaze direction in, neck-muscle controls out.

:class:`HeadController` turns the head's forward axis (the ``head_eyes`` site's +z) onto a
gaze direction, with the head upright (no roll), or holds it upright and straight ahead without
one. It is the teacher (:class:`~biolab.control.Teacher`, ``task="orientation"``) on the 72-216
neck muscles, with choices that make the law ask only for what the neck can deliver:

1. **The posture reference is the target's distribution of rotation over the levels**
   (:func:`neck_posture`): the rotation shared as the passive springs share it (least spring
   energy; with equal stiffnesses, equal angles at every level), followed as firmly as the task
   (posture gains ω², 2ω). With the upright posture as a weak reference (the limbs' gains) the
   task law bends the neck into an S (upper levels flexed, lower ones extended) whose spring and
   gravity torques the muscles cannot produce; sharing the rotation in proportion to the ranges
   of motion instead puts most of an axial turn on C1/C2, whose spring torque only the few
   short suboccipital muscles could balance. Both measured in docs/motor_control.md.
2. **A minimum-jerk turn** (:class:`HeadController`): the orientation follows a smooth path
   instead of a step, which halves the peak angular acceleration the muscles must produce.
3. **Warm-started static optimisation** (:mod:`biolab.control.static_opt`): the same optimum as
   BVLS from scratch, at a fraction of the cost.

A trained neck coordination DNN (``coordination``, :class:`~biolab.control.CoordinationPolicy`)
can take the place of the static optimisation: the controller still plans the turn and computes
the demand (task law, projection, inverse dynamics), the network chooses the activations. A
trained voluntary DNN (``voluntary``, with its reflex DNN or without,
:class:`~biolab.control.NetworkPolicy`) takes the place of all of the teacher: from the planned
turn and the neck's state to activations, no dynamics computed.

The eyes are separate position servos (:meth:`biolab.body.Body.set_gaze`); only neck muscles
are driven here.
"""

from __future__ import annotations

import mujoco
import numpy as np

from ..errors import BiolabError, check_range
from .features import MotorFeatures
from .muscles import activation_bounds, ctrl_for_activation
from .policy import NECK_COORDINATION_OMEGA, CoordinationPolicy, NetworkPolicy, check_motor_model
from .static_opt import Solution
from .teacher import Command, MinimumJerk, Teacher, look_rotation, rotation_error

#: Defaults in one place: task bandwidth ω (rad/s), posture gains (1/s², 1/s), the co-contraction
#: floor (none), the head's frame in the ``head_eyes`` site (+z forward, +y up), the range of gaze
#: directions the neck serves (yaw about the vertical, pitch up positive; degrees) and the IK's
#: iterations.
HEAD_OMEGA = 10.0
HEAD_POSTURE_KP, HEAD_POSTURE_KD = HEAD_OMEGA ** 2, 2 * HEAD_OMEGA
HEAD_FLOOR = 0.0
FORWARD_LOCAL, UP_LOCAL = (0.0, 0.0, 1.0), (0.0, 1.0, 0.0)
YAW_RANGE_DEG, PITCH_RANGE_DEG = 40.0, 20.0
#: Iterations of the neck posture's IK at most, and the step (rad) below which it has converged.
IK_ITERATIONS, IK_TOL = 12, 1e-12
#: Duration (s) of the minimum-jerk turn, and the jump of the gaze target (degrees) that starts
#: a new turn from the head's current orientation (smaller changes move the current turn's goal).
TURN_S = 0.35
REPLAN_DEG = 2.0
#: Control steps per static optimisation (HeadController's ``every``).
HEAD_EVERY = 1


def upright_forward(body) -> np.ndarray:
    """The head's forward axis (world) in the seated upright posture: straight ahead."""
    d = mujoco.MjData(body.model)
    d.qpos[:] = body.seated_qpos
    mujoco.mj_kinematics(body.model, d)
    return d.site_xmat[body.head_eyes_site].reshape(3, 3) @ np.asarray(FORWARD_LOCAL)


def gaze_direction(body, yaw: float, pitch: float, forward=None) -> np.ndarray:
    """World direction ``yaw`` degrees to the left of straight ahead and ``pitch`` degrees up;
    ``forward``: :func:`upright_forward` if already known."""
    f = upright_forward(body) if forward is None else forward
    heading = np.arctan2(f[1], f[0]) + np.radians(yaw)
    elevation = np.arcsin(np.clip(f[2], -1, 1)) + np.radians(pitch)
    return np.array([np.cos(elevation) * np.cos(heading), np.cos(elevation) * np.sin(heading), np.sin(elevation)])


def gaze_angles(body, direction, forward=None) -> tuple[float, float]:
    """(yaw, pitch) degrees of a world direction relative to straight ahead (inverse of
    :func:`gaze_direction`); ``forward``: :func:`upright_forward` if already known."""
    g = _unit(direction)
    f = upright_forward(body) if forward is None else forward
    yaw = np.degrees(np.arctan2(g[1], g[0]) - np.arctan2(f[1], f[0]))
    pitch = np.degrees(np.arcsin(np.clip(g[2], -1, 1)) - np.arcsin(np.clip(f[2], -1, 1)))
    return float((yaw + 180) % 360 - 180), float(pitch)


def _unit(direction) -> np.ndarray:
    g = np.asarray(direction, dtype=float)
    if g.shape != (3,) or not np.isfinite(g).all() or np.linalg.norm(g) < 1e-9:
        raise BiolabError(f"a gaze direction must be 3 finite numbers, not all zero (world frame), got "
                          f"{np.asarray(direction).tolist()}")
    return g / np.linalg.norm(g)


def check_gaze(body, direction, forward=None) -> np.ndarray:
    """The unit gaze direction, refused with one line if outside the neck's range."""
    g = _unit(direction)
    yaw, pitch = gaze_angles(body, g, forward)
    if abs(yaw) > YAW_RANGE_DEG + 1e-9 or abs(pitch) > PITCH_RANGE_DEG + 1e-9:
        raise BiolabError(f"gaze direction yaw {yaw:.1f}°, pitch {pitch:.1f}° is outside the neck's range "
                          f"(yaw ±{YAW_RANGE_DEG:g}°, pitch ±{PITCH_RANGE_DEG:g}° from straight ahead); "
                          "turn the eyes for the rest")
    return g


def neck_posture(body, rotation: np.ndarray, scratch: mujoco.MjData | None = None) -> np.ndarray:
    """Neck joint angles (qpos, ``group('neck').joints`` order) that give the head ``rotation``.

    The rotation is shared among the 21 cervical DOFs as the passive joint springs share it: the
    least spring energy ``Σ kᵢ qᵢ²`` that reaches the orientation (to first order), by the IK step
    ``Δq = K⁻¹ Jᵀ (J K⁻¹ Jᵀ)⁻¹ e`` (``K`` the joint stiffnesses, ``J`` the head's angular
    Jacobian, ``e`` the rotation error) iterated from the upright posture. With the body's equal
    stiffnesses every level turns by about the same angle, and every muscle spanning several
    levels helps all of them. ``scratch``: an ``MjData`` of the body's model to work in (a
    controller keeps one: making one for a whole body costs milliseconds); its state is overwritten.
    """
    m = body.model
    neck = body.group("neck")
    site = neck.end_effector_site
    d = mujoco.MjData(m) if scratch is None else scratch
    d.qpos[:] = body.seated_qpos
    adr, dofs = m.jnt_qposadr[neck.joints], m.jnt_dofadr[neck.joints]
    lo, hi = m.jnt_range[neck.joints].T
    R = 1.0 / m.jnt_stiffness[neck.joints]
    jr = np.zeros((3, m.nv))
    for _ in range(IK_ITERATIONS):
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        err = rotation_error(d.site_xmat[site].reshape(3, 3), np.asarray(rotation, dtype=float))
        mujoco.mj_jacSite(m, d, None, jr, site)
        J = jr[:, dofs]
        JR = J * R
        before = d.qpos[adr].copy()
        d.qpos[adr] = np.clip(before + JR.T @ np.linalg.solve(JR @ J.T, err), lo, hi)
        if np.abs(d.qpos[adr] - before).max() < IK_TOL:     # converged (quadratically: 3-4 steps)
            break
    return d.qpos[adr].copy()


class HeadController:
    """Turns the head towards a gaze direction with the neck muscles, every control step.

    A new gaze direction starts a minimum-jerk turn (:class:`~biolab.control.MinimumJerk`, ``turn``
    seconds) from the head's current orientation to the target, about one fixed axis; the
    teacher follows it (feedforward angular velocity and acceleration) and then holds the
    target. A target that moves by less than ``replan`` degrees from the turn's goal moves the
    goal instead (a foveation estimate that changes a little every step does not restart the
    turn). Without a gaze direction the head is held upright, straight ahead.

    Parameters
    ----------
    body
        A :class:`biolab.body.Body` (any neck resolution).
    omega
        Task bandwidth ω (rad/s) of the teacher's orientation law.
    floor
        Co-contraction floor of the static optimisation (``Teacher``'s ``rest_activation``).
        Solving every step, the feedback alone keeps the hold stable: 0 and 0.1 gave the same
        errors to 0.01° (docs/motor_control.md), so the default is least effort.
    posture_kp, posture_kd
        Gains of the null-space law towards :func:`neck_posture` of the target.
    turn, replan
        Duration of a turn (s) and the target jump (degrees) that starts a new one.
    every
        Solve the static optimisation every ``every`` control steps; in between, the controls
        keep driving the muscles towards the last solution's activations
        (:func:`~biolab.control.ctrl_for_activation`, microseconds), which is what makes the
        controller cheap enough for a 2 ms loop (docs/motor_control.md: cost per step and accuracy for 1 and 5).
    coordination
        A trained neck coordination DNN (:func:`biolab.train.load_model` of
        ``coordination/model.pt``, ``biolab train motor`` on neck data): it chooses the
        activations for the teacher's computed torque in place of the static optimisation
        (:class:`~biolab.control.CoordinationPolicy`); ``None``: the teacher's optimisation.
    coordination_omega
        The task law's bandwidth (rad/s) of the demand the network meets; default
        :data:`~biolab.control.policy.NECK_COORDINATION_OMEGA` (which says why it is stiffer
        than the teacher's ``omega``).
    voluntary, reflex
        A trained neck voluntary DNN (``voluntary/model.pt``) in place of the whole teacher, and
        optionally its reflex DNN (``reflex/model.pt``), which adds its adjustment once a turn
        has ended (``held``: the muscle lengths then, as in the training data); not with
        ``coordination``. Their commands carry no demand (``Command.demand``, ``qacc`` None;
        ``solution.torque``, ``residual`` None): nothing computes the torque they should meet.

    Examples
    --------
    >>> head = HeadController(body)
    >>> for _ in range(250):                      # 0.5 s at 2 ms
    ...     head.step(body.data, gaze_direction(body, 30.0, -10.0))
    """

    def __init__(self, body, omega: float = HEAD_OMEGA, floor: float = HEAD_FLOOR,
                 posture_kp: float = HEAD_POSTURE_KP, posture_kd: float = HEAD_POSTURE_KD,
                 turn: float = TURN_S, replan: float = REPLAN_DEG, every: int = HEAD_EVERY,
                 coordination=None, coordination_omega: float | None = None, voluntary=None, reflex=None):
        owner = "HeadController"
        self.body = body
        neck = body.group("neck")
        self.actuators = neck.actuators
        self.site = neck.end_effector_site
        self.upright = body.seated_qpos[body.model.jnt_qposadr[neck.joints]].copy()
        self.teacher = Teacher(body.model, neck.actuators, neck.joints, self.site, task="orientation",
                               omega=check_range(owner, "omega", omega, 1, 50), rest=self.upright,
                               rest_activation=check_range(owner, "floor", floor, 0, 0.5),
                               posture_kp=check_range(owner, "posture_kp", posture_kp, 0, None),
                               posture_kd=check_range(owner, "posture_kd", posture_kd, 0, None),
                               warm_start=True)
        self.path = MinimumJerk([0.0], [1.0], check_range(owner, "turn", turn, 0.05, 5))
        self.replan = np.radians(check_range(owner, "replan", replan, 0, 180))
        self.forward = upright_forward(body)
        self.gaze = self.goal = self.start = None
        self.start_time = 0.0
        self.every = check_range(owner, "every", every, 1, 50, integer=True)
        self.last, self._count = None, 0
        self._scratch = mujoco.MjData(body.model)
        self._asked = None          # the last gaze direction asked for, before its range check
        self.features = MotorFeatures.of(body, "neck")
        self.policy = None
        self.held = None            # the muscle lengths when the turn ended (the reflex's reference)
        if coordination is not None and voluntary is not None:
            raise BiolabError("HeadController takes a coordination DNN or a voluntary DNN, not both")
        if reflex is not None and voluntary is None:
            raise BiolabError("HeadController: a reflex DNN adjusts a voluntary DNN's activations; give voluntary= too")
        if coordination is not None:
            omega_dnn = NECK_COORDINATION_OMEGA if coordination_omega is None else coordination_omega
            self.policy = CoordinationPolicy(check_motor_model(coordination, self.features, "neck"), self.teacher,
                                             omega_dnn)
        elif voluntary is not None:
            self.policy = NetworkPolicy(check_motor_model(voluntary, self.features, "neck", "voluntary"),
                                        None if reflex is None else check_motor_model(reflex, self.features, "neck", "reflex"))

    def aim(self, data: mujoco.MjData, gaze_direction=None, restart: bool = False) -> None:
        """Set the gaze direction (world, within the neck's range; None: upright, straight ahead);
        ``restart``: start a new turn from the head's current orientation however small the change."""
        if not restart and self.gaze is not None and (
                self._asked is None if gaze_direction is None
                else self._asked is not None and np.array_equal(gaze_direction, self._asked)):
            return      # asked again, every 2 ms step between two vision frames: nothing to do
        g = self.forward if gaze_direction is None else check_gaze(self.body, gaze_direction, self.forward)
        self._asked = None if gaze_direction is None else np.array(gaze_direction, dtype=float)
        if not restart and self.gaze is not None and np.array_equal(g, self.gaze):
            return
        goal = look_rotation(g, forward_local=FORWARD_LOCAL, up_local=UP_LOCAL)
        if restart or self.goal is None or _angle(goal, self.goal) > self.replan:
            self.start = data.site_xmat[self.site].reshape(3, 3).copy()
            self.start_time = data.time
            self.held = None
        self.gaze, self.goal = g, goal
        if not isinstance(self.policy, NetworkPolicy):   # the teacher's posture term; a voluntary DNN has none
            self.teacher.rest = neck_posture(self.body, goal, self._scratch)

    def reference(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The turn's orientation (3×3), angular velocity and acceleration (world) ``t`` s after its start."""
        q0, q1, axis = np.empty(4), np.empty(4), np.empty(3)
        mujoco.mju_mat2Quat(q0, self.start.reshape(-1))
        mujoco.mju_mat2Quat(q1, self.goal.reshape(-1))
        mujoco.mju_subQuat(axis, q1, q0)               # q1 = q0 · exp(axis), axis in the start frame
        s, ds, dds = (x[0] for x in self.path.at(t))
        mujoco.mju_quatIntegrate(q0, axis, s)
        rotation = np.empty(9)
        mujoco.mju_quat2Mat(rotation, q0)
        world = self.start @ axis
        return rotation.reshape(3, 3), ds * world, dds * world

    def control(self, data: mujoco.MjData, gaze_direction=None) -> Command:
        """Set the neck muscles' controls in ``data`` (a state after ``mj_step1`` or ``mj_forward``).

        Parameters
        ----------
        data
            The simulation state; only ``data.ctrl`` of the neck muscles is written.
        gaze_direction
            World direction to look along, or None to hold the head upright, straight ahead.

        Returns
        -------
        Command
            The teacher's last command (controls, static optimisation with its torque residual);
            on the steps between two solves (``every``), that command with this step's controls.
            With a coordination DNN, its activations' command: the demand's
            :meth:`~biolab.control.Demand.solution_for` them, whose residual is the network's;
            with a voluntary DNN, its activations' command without a demand.
        """
        self.aim(data, gaze_direction)
        if self.held is None and data.time - self.start_time >= self.path.duration - 1e-9:
            self.held = self.features.lengths(data)
        if self.last is None or self._count % self.every == 0:
            reference = self.reference(data.time - self.start_time)
            if self.policy is None:
                self.last = self.teacher.command(data, *reference)
            else:
                self.last = self._network_command(data, reference)
            data.ctrl[self.actuators] = self.last.ctrl
        else:
            data.ctrl[self.actuators] = ctrl_for_activation(self.body.model, data, self.actuators,
                                                            self.last.solution.activation)
        self._count += 1
        return self.last

    def _network_command(self, data: mujoco.MjData, reference) -> Command:
        """The network's activations, reached as fast as activation dynamics allow
        (:class:`~biolab.control.MotorController`'s rule), as a :class:`Command`."""
        act = data.act[self.features.actadr].copy()
        delta = self.policy(self, data, reference)
        dem = self.policy.last if isinstance(self.policy, CoordinationPolicy) else None
        lower, upper = (dem.lower, dem.upper) if dem is not None else \
            activation_bounds(self.body.model, data, self.actuators)
        target = np.clip(act + delta, np.maximum(lower, 0.0), np.minimum(np.maximum(upper, lower), 1.0))
        ctrl = ctrl_for_activation(self.body.model, data, self.actuators, target)
        if dem is None:
            error = rotation_error(data.site_xmat[self.site].reshape(3, 3), reference[0])
            return Command(ctrl, Solution(target, np.zeros(0), None, None), None, error, act + delta, None)
        return Command(ctrl, dem.solution_for(target, self.teacher.effort_weight), dem.qacc, dem.error, act + delta, dem)

    def step(self, data: mujoco.MjData, gaze_direction=None) -> Command:
        """One MuJoCo step (``mj_step1`` → :meth:`control` → ``mj_step2``) under the controller."""
        mujoco.mj_step1(self.body.model, data)
        cmd = self.control(data, gaze_direction)
        mujoco.mj_step2(self.body.model, data)
        return cmd

    def error(self, data: mujoco.MjData) -> float:
        """Angle (degrees) between the head's forward axis and the gaze direction (straight ahead
        before any is set)."""
        forward = data.site_xmat[self.site].reshape(3, 3) @ np.asarray(FORWARD_LOCAL)
        gaze = self.forward if self.gaze is None else self.gaze
        return float(np.degrees(np.arccos(np.clip(forward @ gaze, -1, 1))))


def head_roll(body, data: mujoco.MjData) -> float:
    """Roll of the head (degrees): elevation of its left-right axis above the horizontal."""
    side = data.site_xmat[body.head_eyes_site].reshape(3, 3)[:, 0]
    return float(np.degrees(np.arcsin(np.clip(side[2], -1, 1))))


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    """Angle (rad) of the rotation between two rotation matrices."""
    return float(np.arccos(np.clip((np.trace(a.T @ b) - 1) / 2, -1, 1)))


#: Axes (world, the seated human faces −y with its left on +x) of :func:`max_head_moments`.
MOMENT_AXES = {"yaw_left": (0.0, 0.0, 1.0), "yaw_right": (0.0, 0.0, -1.0),
               "flexion": (1.0, 0.0, 0.0), "extension": (-1.0, 0.0, 0.0),
               "lateral_left": (0.0, -1.0, 0.0), "lateral_right": (0.0, 1.0, 0.0)}


def max_head_moments(body, tolerance: float = 0.01) -> dict[str, float]:
    """The largest moment (N·m) the neck muscles can exert with the upright head, per direction.

    As against a dynamometer: exerting a moment ``s·u`` with the head means producing the
    generalized forces ``Jᵀ s u`` (``J`` the head's angular Jacobian) on top of those that hold
    the head against gravity and the passive springs, on all 21 cervical DOFs at once, with
    activations in [0, 1] at the muscles' upright lengths. The largest such ``s`` (bisection on
    the static optimisation's residual, to ``tolerance`` N·m) is the model's maximum isometric
    moment, comparable to measured neck strength (docs/motor_control.md). ``flexion`` exerts the chin down.
    """
    from .muscles import force_affine, moment_matrix
    from .static_opt import solve_activations

    m = body.model
    neck = body.group("neck")
    dofs = m.jnt_dofadr[neck.joints]
    d = mujoco.MjData(m)
    d.qpos[:] = body.seated_qpos
    mujoco.mj_forward(m, d)
    moments = moment_matrix(m, d)[np.ix_(neck.actuators, dofs)]
    gain, bias = force_affine(m, d, neck.actuators)
    base = d.qfrc_bias[dofs] - d.qfrc_passive[dofs] - moments.T @ bias
    jr = np.zeros((3, m.nv))
    mujoco.mj_jacBody(m, d, None, jr, body.head_body)
    J = jr[:, dofs]
    n = len(neck.actuators)

    def holds(s, axis):
        sol = solve_activations(moments * gain[:, None], base + J.T @ (s * np.asarray(axis)), np.zeros(n),
                                np.ones(n), effort_weight=1e-8)
        return np.linalg.norm(sol.residual) < 1e-3 * max(1.0, s)

    out = {}
    for name, axis in MOMENT_AXES.items():
        lo, hi = 0.0, 200.0
        while hi - lo > tolerance:
            mid = (lo + hi) / 2
            lo, hi = (mid, hi) if holds(mid, axis) else (lo, mid)
        out[name] = round(lo, 3)
    return out
