"""The motor teacher against MuJoCo's own muscle model and closed-form checks.

Runs on myo_sim's ``myoarm_r`` (63 muscles, 38 DOFs, 11 shoulder-rhythm equality constraints)
with a site at the hand's centre; the same code serves any complex of the lab's body.
"""

import mujoco
import numpy as np
import pytest

from biolab import BiolabError
from biolab.control import (MinimumJerk, Teacher, activation_bounds, ctrl_for_activation,
                            force_affine, look_rotation, moment_matrix, muscle_actuators,
                            reach_trials, sample_posture, solve_activations)

import myo_sim


@pytest.fixture(scope="module")
def arm():
    spec = myo_sim.load_spec("myoarm_r")
    spec.body("capitate_r").add_site(name="hand", pos=[0, -0.03, 0])
    model = spec.compile()
    model.actuator_actearly[:] = 1
    return model


@pytest.fixture
def data(arm):
    d = mujoco.MjData(arm)
    mujoco.mj_forward(arm, d)
    return d


def test_force_affine_matches_mujoco_forward(arm, data):
    rng = np.random.default_rng(0)
    acts = muscle_actuators(arm)
    assert acts.size == 63
    data.qpos[:] = arm.qpos0 + rng.normal(0, 0.05, arm.nq)
    data.qvel[:] = rng.normal(0, 0.5, arm.nv)
    data.act[:] = rng.uniform(0, 1, arm.na)
    data.ctrl[acts] = data.act[arm.actuator_actadr[acts]]   # act_dot = 0: actearly reads act itself
    mujoco.mj_forward(arm, data)
    gain, bias = force_affine(arm, data, acts)
    act = data.act[arm.actuator_actadr[acts]]
    np.testing.assert_allclose(gain * act + bias, data.actuator_force[acts], rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(moment_matrix(arm, data)[acts].T @ (gain * act + bias),
                               data.qfrc_actuator, atol=1e-9)


def test_force_affine_equals_mujocos_muscle_curves(arm):
    """The vectorised curves against MuJoCo's mju_muscleGain / mju_muscleBias, muscle by muscle,
    over lengths and velocities that visit every piece of them (outside the range, the four
    half-quadratics, shortening to the limit and lengthening past fvmax) and both force modes."""
    acts = muscle_actuators(arm)
    d = mujoco.MjData(arm)
    mujoco.mj_forward(arm, d)
    rng = np.random.default_rng(3)
    gainprm, biasprm = arm.actuator_gainprm.copy(), arm.actuator_biasprm.copy()
    try:
        for trial in range(4):
            if trial % 2:      # the automatic force: F0 = scale / acc0
                arm.actuator_gainprm[acts, 2] = arm.actuator_biasprm[acts, 2] = -1
            lr = arm.actuator_lengthrange[acts]
            span = lr[:, 1] - lr[:, 0]
            d.actuator_length[acts] = lr[:, 0] + span * rng.uniform(-0.6, 1.6, acts.size)
            d.actuator_velocity[acts] = span * rng.uniform(-3, 3, acts.size)
            gain, bias = force_affine(arm, d, acts)
            want_gain = [mujoco.mju_muscleGain(d.actuator_length[i], d.actuator_velocity[i],
                                               arm.actuator_lengthrange[i], arm.actuator_acc0[i],
                                               arm.actuator_gainprm[i, :9]) for i in acts]
            want_bias = [mujoco.mju_muscleBias(d.actuator_length[i], arm.actuator_lengthrange[i],
                                               arm.actuator_acc0[i], arm.actuator_biasprm[i, :9]) for i in acts]
            np.testing.assert_allclose(gain, want_gain, rtol=1e-13, atol=1e-12)
            np.testing.assert_allclose(bias, want_bias, rtol=1e-13, atol=1e-12)
            assert (gain == 0).any() and (gain < 0).any() and (bias == 0).any() and (bias < 0).any()
    finally:
        arm.actuator_gainprm[:], arm.actuator_biasprm[:] = gainprm, biasprm


def test_activation_dynamics_inverted(arm, data):
    rng = np.random.default_rng(1)
    acts = muscle_actuators(arm)
    data.act[:] = rng.uniform(0, 1, arm.na)
    mujoco.mj_forward(arm, data)
    lo, hi = activation_bounds(arm, data, acts)
    act = data.act[arm.actuator_actadr[acts]].copy()
    # The bounds are what full and no control give through MuJoCo's own dynamics.
    prm = arm.actuator_dynprm[acts, :3]
    dt = arm.opt.timestep
    np.testing.assert_allclose(hi, [a + dt * mujoco.mju_muscleDynamics(1.0, a, p) for a, p in zip(act, prm)])
    np.testing.assert_allclose(lo, [a + dt * mujoco.mju_muscleDynamics(0.0, a, p) for a, p in zip(act, prm)])
    target = rng.uniform(lo, hi)
    data.ctrl[acts] = ctrl_for_activation(arm, data, acts, target)
    mujoco.mj_step(arm, data)
    np.testing.assert_allclose(data.act[arm.actuator_actadr[acts]], target, atol=1e-9)


def test_static_optimisation_recovers_a_feasible_torque(arm, data):
    rng = np.random.default_rng(2)
    acts = muscle_actuators(arm)
    gain, _ = force_affine(arm, data, acts)
    A = moment_matrix(arm, data)[acts] * gain[:, None]
    truth = rng.uniform(0, 0.6, acts.size)
    sol = solve_activations(A, A.T @ truth, np.zeros(acts.size), np.ones(acts.size))
    assert sol.relative_residual < 1e-3
    assert np.all((sol.activation >= 0) & (sol.activation <= 1))
    # Least effort: never more squared activation than the activations that made the torque.
    assert np.sum(sol.activation ** 2) <= np.sum(truth ** 2) + 1e-9


def test_static_optimisation_degrades_gracefully_when_unreachable(arm, data):
    acts = muscle_actuators(arm)
    gain, _ = force_affine(arm, data, acts)
    A = moment_matrix(arm, data)[acts] * gain[:, None]
    upper = np.full(acts.size, 0.01)
    sol = solve_activations(A, A.T @ np.ones(acts.size), np.zeros(acts.size), upper)
    assert np.all(sol.activation <= upper + 1e-12)
    assert 0.5 < sol.relative_residual < 1.0   # the best it can do, and it says so


def test_equality_forces_are_unknowns_not_errors():
    # Two DOFs coupled q1 = q2 (J = [1, -1]); one muscle acting on DOF 1 only. A torque (1, 1)
    # cannot come from the muscle alone, but with the coupling force it is the muscle's 2 N·m.
    A = np.array([[1.0, 0.0]])
    sol = solve_activations(A * 2, np.array([1.0, 1.0]), np.zeros(1), np.ones(1),
                            J=np.array([[1.0, -1.0]]), effort_weight=1e-10)
    assert sol.relative_residual < 1e-6 and sol.activation[0] == pytest.approx(1.0)
    assert sol.constraint_force[0] == pytest.approx(-1.0)


def test_static_optimisation_never_returns_nan(monkeypatch):
    # Where DAQP reports no optimum the problem goes to SciPy's BVLS, which once returned NaN on a
    # reaching arm's step; the solver then falls back to the trust-region method on the same
    # problem, whose answer is DAQP's where DAQP works.
    import biolab.control.static_opt as so

    rng = np.random.default_rng(0)
    A, tau = rng.normal(size=(6, 4)), rng.normal(size=4)
    good = solve_activations(A, tau, np.zeros(6), np.ones(6))
    real = so.lsq_linear

    def failing(*args, method, **kw):
        result = real(*args, method=method, **kw)
        if method == "bvls":
            result.x = np.full_like(result.x, np.nan)
        return result

    monkeypatch.setattr(so, "lsq_linear", failing)
    monkeypatch.setattr(so, "_daqp", lambda *args: (None, None))
    sol = solve_activations(A, tau, np.zeros(6), np.ones(6))
    assert np.isfinite(sol.activation).all()
    np.testing.assert_allclose(sol.activation, good.activation, atol=1e-5)


def test_minimum_jerk_path():
    path = MinimumJerk([0, 0, 0], [1, 2, 0], 0.5)
    p, v, a = path.at(0.25)
    np.testing.assert_allclose(p, [0.5, 1.0, 0.0])
    np.testing.assert_allclose(v, np.array([1, 2, 0]) * 1.875 / 0.5)   # peak speed 15/8 · D/T
    np.testing.assert_allclose(a, 0, atol=1e-12)
    for t in (0.0, 0.5, 0.7):
        np.testing.assert_allclose(path.at(t)[1], 0, atol=1e-12)
    np.testing.assert_allclose(path.at(0.7)[0], [1, 2, 0])



def test_minimum_jerk_path_from_motion_is_continuous_and_least_jerk():
    """A re-plan from a path's own state mid-reach: position, velocity and acceleration carry
    over, it ends at rest on the new goal, and among quintics with those ends it has the least
    jerk (Hoff & Arbib 1993), checked against a finite-difference integral of jerk²."""
    first = MinimumJerk([0, 0, 0], [1, 2, 0], 0.5)
    p0, v0, a0 = first.at(0.2)
    second = MinimumJerk(p0, [0.5, 1, 1], 0.3, velocity=v0, acceleration=a0)
    for got, want in zip(second.at(0.0), (p0, v0, a0)):
        np.testing.assert_allclose(got, want, atol=1e-12)
    p, v, a = second.at(0.3 - 1e-9)
    np.testing.assert_allclose(p, [0.5, 1, 1], atol=1e-7)
    np.testing.assert_allclose(v, 0, atol=1e-5)
    np.testing.assert_allclose(a, 0, atol=1e-3)
    np.testing.assert_allclose(second.at(1.0)[0], [0.5, 1, 1])

    t = np.linspace(0, 0.3, 3001)
    acc = np.array([second.at(x)[2][2] for x in t])

    def jerk2(acceleration):
        return float(np.sum(np.gradient(acceleration, t) ** 2) * (t[1] - t[0]))
    # a perturbation that keeps all six boundary conditions: s³(1 - s)³ and its derivatives vanish at both ends
    s = t / 0.3
    bump = (s ** 3 * (1 - s) ** 3)
    bump_acc = np.gradient(np.gradient(bump, t), t)
    assert jerk2(acc) < min(jerk2(acc + 0.5 * bump_acc), jerk2(acc - 0.5 * bump_acc))

def test_look_rotation():
    R = look_rotation([0, 1, 0])
    np.testing.assert_allclose(R @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(R @ [0, 0, 1], [0, 0, 1], atol=1e-12)   # stays upright
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    with pytest.raises(BiolabError):
        look_rotation([0, 0, 1])   # straight up: no defined roll


def test_sampled_postures_satisfy_the_shoulder_rhythm(arm, data):
    sample_posture(arm, data, np.arange(arm.njnt), np.random.default_rng(4))
    eq = data.efc_type[:data.nefc] == int(mujoco.mjtConstraint.mjCNSTR_EQUALITY)
    assert eq.sum() == arm.neq and np.abs(data.efc_pos[:data.nefc][eq]).max() < 1e-9


def test_joint_couplings_equal_numpys_polynomials_one_by_one(arm, data):
    """All couplings at once give, to the bit, what numpy.polyval gives per equality; a
    deactivated equality leaves its joint alone."""
    from biolab.control import satisfy_joint_equalities

    rng = np.random.default_rng(8)
    eqs = [e for e in range(arm.neq) if int(arm.eq_type[e]) == int(mujoco.mjtEq.mjEQ_JOINT) and arm.eq_obj2id[e] >= 0]
    assert len(eqs) >= 5
    off = eqs[0]
    data.eq_active[off] = 0
    lo, hi = arm.jnt_range[:, 0], arm.jnt_range[:, 1]
    data.qpos[arm.jnt_qposadr] = lo + rng.uniform(0.2, 0.8, arm.njnt) * (hi - lo)
    before = data.qpos.copy()
    satisfy_joint_equalities(arm, data)
    for e in eqs:
        a, b = arm.jnt_qposadr[arm.eq_obj1id[e]], arm.jnt_qposadr[arm.eq_obj2id[e]]
        want = before[a] if e == off else arm.qpos0[a] + np.polyval(arm.eq_data[e, 4::-1], data.qpos[b] - arm.qpos0[b])
        assert data.qpos[a] == want, (e, data.qpos[a], want)
    data.eq_active[off] = 1


def test_teacher_holds_the_hand_against_gravity(arm, data):
    acts = muscle_actuators(arm)
    sample_posture(arm, data, np.arange(arm.njnt), np.random.default_rng(5))
    rest = data.qpos[arm.jnt_qposadr].copy()
    teacher = Teacher(arm, acts, np.arange(arm.njnt), "hand", rest=rest)
    site = arm.site("hand").id
    start = data.site_xpos[site].copy()
    cmds = [teacher.step(data, start) for _ in range(150)]   # 0.3 s
    drift = np.linalg.norm(data.site_xpos[site] - start)
    assert drift < 2e-3, drift
    assert np.median([c.solution.relative_residual for c in cmds]) < 0.01
    assert max(c.ctrl.max() for c in cmds) <= 1 and min(c.ctrl.min() for c in cmds) >= 0
    # Without the teacher the same arm falls: the hold is the teacher's doing.
    free = mujoco.MjData(arm)
    free.qpos[:] = data.qpos
    free.qpos[arm.jnt_qposadr] = rest
    mujoco.mj_forward(arm, free)
    for _ in range(150):
        mujoco.mj_step(arm, free)
    assert np.linalg.norm(free.site_xpos[site] - start) > 10 * max(drift, 1e-3)


@pytest.fixture(scope="module")
def body():
    import biolab.body as bb

    return bb.build_body()


def test_orientation_task_turns_the_head_kinematically(body):
    # The task layer alone (desired accelerations integrated exactly, no muscles): the head's
    # forward axis converges on the commanded gaze and stays upright.
    body.reset()
    m, d = body.model, body.data
    neck = body.group("neck")
    site = neck.end_effector_site
    head = d.xmat[m.site_bodyid[site]].reshape(3, 3)
    frame = d.site_xmat[site].reshape(3, 3)
    forward, up = frame.T @ head[:, 0], frame.T @ head[:, 1]   # the head's x forward, y up
    yaw = np.arctan2(head[1, 0], head[0, 0]) + np.radians(20)
    gaze = np.array([np.cos(yaw), np.sin(yaw), 0.15])
    gaze /= np.linalg.norm(gaze)
    teacher = Teacher(m, neck.actuators, neck.joints, site, task="orientation",
                      rest=d.qpos[m.jnt_qposadr[neck.joints]].copy())
    target = look_rotation(gaze, forward_local=forward, up_local=up)
    for _ in range(400):
        mujoco.mj_forward(m, d)
        cmd = teacher.command(d, target)
        d.qvel[teacher.dofs] += cmd.qacc * m.opt.timestep
        mujoco.mj_integratePos(m, d.qpos, d.qvel, m.opt.timestep)
    mujoco.mj_forward(m, d)
    frame = d.site_xmat[site].reshape(3, 3)
    assert np.degrees(np.arccos(np.clip((frame @ forward) @ gaze, -1, 1))) < 0.5
    assert (frame @ up)[2] > 0.95


def test_teacher_reaches_with_the_bodys_left_arm(body):
    report = reach_trials(body, "left_arm", n=3, seed=1)
    s = report.summary()
    assert s["distance_median_m"] > 0.2              # real reaches, not a hold
    assert s["final_error_median_m"] < 0.02, s       # the DNN bar (2 cm) met by the teacher
    assert s["relative_residual_median"] < 0.05, s


def test_a_raised_thigh_sinks_and_the_seated_leg_holds(body):
    from biolab.control.evaluate import HOLD_TOLERANCE_M, holds
    from biolab.control.workspace import satisfy_joint_equalities

    m, d = body.model, body.data
    body.reset()
    assert holds(body, "right_leg")
    body.reset()
    g = body.group("right_leg")
    for name, value in (("hip_flexion_r", 1.63), ("knee_angle_r", 0.1)):    # the thigh 93° up, the knee straight
        d.qpos[m.joint(name).qposadr[0]] = value
    satisfy_joint_equalities(m, d)
    mujoco.mj_forward(m, d)
    start = d.site_xpos[g.end_effector_site].copy()
    assert not holds(body, "right_leg")
    assert np.linalg.norm(d.site_xpos[g.end_effector_site] - start) > 3 * HOLD_TOLERANCE_M


def test_teacher_kicks_to_targets_the_leg_can_hold(body):
    # Drawn from the whole range, half these targets were out of the muscles' reach (ends 0.1-8.3
    # cm off, median 4.0, on this seed): the hold check is what keeps them out.
    report = reach_trials(body, "right_leg", n=6, seed=2)
    s = report.summary()
    assert s["distance_median_m"] > 0.2, s
    assert s["final_error_median_m"] < 0.03, s       # the foot's DNN bar (3 cm) met by the teacher
    assert max(report.final_error) < 0.05, s


def test_teacher_rejects_bad_input(arm, data):
    acts = muscle_actuators(arm)
    with pytest.raises(BiolabError, match="not a site"):
        Teacher(arm, acts, np.arange(arm.njnt), "no_such_site")
    with pytest.raises(BiolabError, match="not MuJoCo muscles"):
        force_affine(arm, data, [arm.nu + 5])
    teacher = Teacher(arm, acts, np.arange(arm.njnt), "hand")
    with pytest.raises(BiolabError, match="3 finite numbers"):
        teacher.command(data, [0.0, np.nan, 1.0])


def _check_demand(teacher, data, target, checked):
    from scipy.optimize import lsq_linear, nnls

    dem = teacher.demand(data, target)
    cmd = teacher.command(data, target, desired=True)
    np.testing.assert_array_equal(dem.torque, cmd.solution.torque)
    C, d, B = dem.residual_factor()
    limits = dem.limits.shape[0]
    assert B.shape == (len(dem.torque),) * 2 and not B[:, limits:].any()
    np.testing.assert_allclose(dem.weight @ dem.inertia @ dem.weight.T, np.eye(len(dem.torque)), atol=1e-8)
    own = np.linalg.norm(dem.weight @ cmd.solution.residual) ** 2
    y = C @ cmd.solution.activation - d
    best = nnls(B[:, :limits], -y)[1] ** 2 if limits else y @ y
    np.testing.assert_allclose(best, own, rtol=1e-6, atol=1e-8)
    m = len(teacher.actuators)
    w = np.sqrt(teacher.effort_weight)
    A = np.block([[C, B[:, :limits]], [w * np.eye(m), np.zeros((m, limits))]])
    oracle = lsq_linear(A, np.concatenate([d, np.full(m, w * teacher.rest_activation)]),
                        bounds=(np.zeros(m + limits), np.r_[np.ones(m), np.full(limits, np.inf)]), method="bvls").x[:m]

    def objective(a):
        r = C @ a - d
        return (nnls(B[:, :limits], -r)[1] ** 2 if limits else r @ r) + w ** 2 * np.sum((a - teacher.rest_activation) ** 2)

    # Compared by value: on the leg, whose residual curvature (up to 1e4) dwarfs the effort's
    # (w = 1e-4), activations 0.6 apart differ by about w in the objective, the accuracy the
    # static optimisation's normal equations leave in the effort term.
    np.testing.assert_allclose(objective(cmd.desired), objective(oracle), rtol=1e-6, atol=2 * teacher.effort_weight)
    checked["limits" if limits else "no limits"] += 1


def test_demand_is_the_problem_the_teacher_solves(arm, data, body):
    # The residual factor rebuilds the static optimisation from the demand alone: SciPy's BVLS on
    # ‖C a − d + B μ‖² + w ‖a − a_rest‖² over a in [0, 1] and limit forces μ ≥ 0 finds the
    # teacher's desired activations, and at the teacher's own activations the residual left by
    # the best μ ≥ 0 (SciPy's NNLS) is the teacher's own. Random arm states press no limit; a
    # kick of the seated leg presses some.
    from biolab.control import MotorController, MotorFeatures, TeacherPolicy, draw_reach, motor_teacher

    acts = muscle_actuators(arm)
    rng = np.random.default_rng(3)
    checked = {"no limits": 0, "limits": 0}
    for _ in range(4):
        sample_posture(arm, data, np.arange(arm.njnt), rng)
        data.qvel[:] = 0.2 * rng.standard_normal(arm.nv)
        mujoco.mj_forward(arm, data)
        teacher = Teacher(arm, acts, np.arange(arm.njnt), "hand", rest_activation=0.25)
        _check_demand(teacher, data, data.site_xpos[arm.site("hand").id] + rng.uniform(-0.1, 0.1, 3), checked)
    m, d = body.model, body.data
    target = draw_reach(body, "right_leg", np.random.default_rng(0), body.neck_tone())
    controller = MotorController(m, MotorFeatures.of(body, "right_leg"), TeacherPolicy(motor_teacher(body, "right_leg")))
    controller.reset(d, target)
    for k in range(200):
        controller.step(d)
        if k % 20 == 0:
            _check_demand(motor_teacher(body, "right_leg"), d, controller.plan(d.time - controller.start_time)[0], checked)
    assert checked["no limits"] >= 2 and checked["limits"] >= 2, checked


def test_a_demand_can_ask_for_its_own_task_bandwidth(arm, data):
    # The task law ẍ* = ω² e + 2ω (v_ref − J q̇) − J̇ q̇ with the ω a demand is asked for: the
    # desired accelerations meet it (no limit pressed; to 1e-3, the projection being damped by
    # 1e-4 per row), and asking a teacher of ω 10
    # for ω 20 gives the demand of a teacher of ω 20.
    acts = muscle_actuators(arm)
    rng = np.random.default_rng(5)
    sample_posture(arm, data, np.arange(arm.njnt), rng)
    data.qvel[:] = 0.2 * rng.standard_normal(arm.nv)
    mujoco.mj_forward(arm, data)
    site = arm.site("hand").id
    target = data.site_xpos[site] + rng.uniform(-0.1, 0.1, 3)
    jac, jac_dot, rot = np.zeros((3, arm.nv)), np.zeros((3, arm.nv)), np.zeros((3, arm.nv))
    mujoco.mj_jacSite(arm, data, jac, rot, site)
    mujoco.mj_jacDot(arm, data, jac_dot, rot, data.site_xpos[site], arm.site_bodyid[site])
    teacher = Teacher(arm, acts, np.arange(arm.njnt), "hand", rest_activation=0.25)
    stiff = Teacher(arm, acts, np.arange(arm.njnt), "hand", rest_activation=0.25, omega=20.0)
    asked = teacher.demand(data, target, omega=20.0)
    assert asked.limits.shape[0] == 0
    for omega, dem in ((10.0, teacher.demand(data, target)), (20.0, asked)):
        law = omega ** 2 * (target - data.site_xpos[site]) - 2 * omega * jac @ data.qvel - jac_dot @ data.qvel
        full = np.zeros(arm.nv)
        full[teacher.dofs] = dem.qacc
        np.testing.assert_allclose(jac @ full, law, rtol=1e-3, atol=1e-3 * np.abs(law).max())
    np.testing.assert_array_equal(asked.torque, stiff.demand(data, target).torque)
    assert np.abs(asked.torque - teacher.demand(data, target).torque).max() > 1.0


def test_the_task_factor_is_the_share_of_the_residual_the_hand_feels(body):
    # MuJoCo is the oracle: a torque error r on the arm's DOFs (the muscles' torque minus the
    # demand, for random activations) changes the hand's acceleration by J Δq̈ under the
    # equality constraints (mj_forward with qfrc_applied = r); the same with unit hand forces
    # gives the constrained task inertia Λ. The task factor H maps the residual s = C a − d to
    # Λ^(1/2) J Δq̈, and its rows are orthonormal.
    from biolab.control import motor_teacher, start_random_reach

    m, d = body.model, body.data
    teacher = motor_teacher(body, "left_arm")
    D, rng, checked = teacher.dofs, np.random.default_rng(4), 0
    jac = np.zeros((3, m.nv))

    def hand_acceleration(force):
        mujoco.mj_forward(m, d)
        before = jac @ d.qacc
        d.qfrc_applied[D] = force
        mujoco.mj_forward(m, d)
        d.qfrc_applied[:] = 0.0
        return jac @ d.qacc - before

    while checked < 2:
        target = start_random_reach(body, "left_arm", rng)
        mujoco.mj_forward(m, d)
        dem = teacher.demand(d, target)
        if dem.limits.shape[0]:
            continue
        H = dem.task_factor()
        np.testing.assert_allclose(H @ H.T, np.eye(3), atol=1e-9)
        C, dd, _ = dem.residual_factor()
        a = rng.uniform(0, 0.5, len(teacher.actuators))
        s = C @ a - dd
        mujoco.mj_jacSite(m, d, jac, None, teacher.site)
        inv_task_inertia = np.column_stack([hand_acceleration(jac[i, D]) for i in range(3)])
        vals, vecs = np.linalg.eigh(0.5 * (inv_task_inertia + inv_task_inertia.T))
        want = vecs @ np.diag(vals ** -0.5) @ vecs.T @ hand_acceleration(dem.effect.T @ a - dem.torque)
        np.testing.assert_allclose(H @ s, want, rtol=0, atol=2e-3 * np.linalg.norm(want))
        assert np.linalg.norm(H @ s) < 0.9 * np.linalg.norm(s)       # the hand feels only a share
        checked += 1
