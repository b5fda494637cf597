"""The head turned to a gaze direction by the neck muscles (biolab.control.head).

Oracles: SciPy's BVLS from scratch for the warm-started static optimisation, MuJoCo's forward
kinematics for the neck posture and every error, MuJoCo's own muscle and activation dynamics in
every closed-loop step (gravity on, no joint actuators on the neck).
"""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pytest

from biolab.body import build_body
from biolab.cli import main
from biolab.control import (HeadController, gaze_angles, gaze_direction, head_roll, head_turn_trials,
                            look_rotation, neck_posture, solve_activations)
from biolab.control.head import FORWARD_LOCAL, UP_LOCAL
from biolab.errors import BiolabError


@pytest.fixture(scope="module")
def body():
    return build_body()


def start_upright(body):
    """The upright head at rest, the neck at its tone (head_turn_trials' start)."""
    m, d = body.model, body.data
    neck = body.group("neck").actuators
    body.reset()
    tone = body.neck_tone()
    d.act[m.actuator_actadr[neck]] = tone
    d.ctrl[neck] = tone
    mujoco.mj_forward(m, d)


def test_warm_start_finds_bvls_optimum():
    # DAQP from scratch and warm from the previous step's multipliers, against SciPy's BVLS from
    # scratch on the same problems, joint-limit rows joining between the two steps included.
    rng = np.random.default_rng(0)
    for k in range(40):
        A = rng.normal(size=(30, 9))
        lo = np.clip(rng.uniform(-0.1, 0.6, 30), 0, 1)
        hi = np.minimum(lo + rng.uniform(0.0, 0.4, 30), 1)
        J = rng.normal(size=(2, 9))
        limits = rng.normal(size=(k % 3, 9))
        tau = rng.normal(size=9) * 2
        previous = solve_activations(A, tau, lo, hi, J, J_limit=limits[:1])
        tau2 = tau + rng.normal(size=9) * 0.3       # the next step's problem
        cold = solve_activations(A, tau2, lo, hi, J, J_limit=limits)
        warm = solve_activations(A, tau2, lo, hi, J, J_limit=limits, start=previous)
        oracle = solve_activations(A, tau2, lo, hi, J, J_limit=limits, solver="bvls")
        assert previous.dual is not None and warm.dual is not None and oracle.dual is None
        for sol in (cold, warm):
            np.testing.assert_allclose(sol.activation, oracle.activation, atol=1e-9)
            np.testing.assert_allclose(sol.residual, oracle.residual, atol=1e-8)
            assert np.all(sol.constraint_force[2:] >= 0)      # limit forces push, never pull


def test_neck_posture_reaches_the_orientation_sharing_it_over_levels(body):
    m = body.model
    neck = body.group("neck")
    for yaw, pitch in ((35.0, 0.0), (-20.0, -15.0), (10.0, 18.0)):
        target = look_rotation(gaze_direction(body, yaw, pitch), forward_local=FORWARD_LOCAL, up_local=UP_LOCAL)
        q = neck_posture(body, target)
        d = mujoco.MjData(m)
        d.qpos[:] = body.seated_qpos
        d.qpos[m.jnt_qposadr[neck.joints]] = q
        mujoco.mj_kinematics(m, d)
        frame = d.site_xmat[body.head_eyes_site].reshape(3, 3)
        np.testing.assert_allclose(frame, target, atol=1e-6)
        assert gaze_angles(body, frame @ FORWARD_LOCAL) == pytest.approx((yaw, pitch), abs=1e-4)
        axial = np.degrees(q[2::3])                 # flexion, lateral, axial per level
        if abs(yaw) > 15:                            # equal springs: every level turns alike
            assert np.ptp(axial) < 0.2 * abs(axial).mean()


@pytest.mark.parametrize("yaw, pitch", [(30.0, 0.0), (-25.0, 0.0), (15.0, 10.0)])
def test_head_turns_to_the_gaze_with_muscles(body, yaw, pitch):
    start_upright(body)
    m, d = body.model, body.data
    others = np.setdiff1d(np.arange(m.nu), body.group("neck").actuators)
    ctrl_others = d.ctrl[others].copy()
    head = HeadController(body)
    gaze = gaze_direction(body, yaw, pitch)
    assert head.error(d) < 0.1                       # upright, straight ahead
    head.aim(d, gaze)
    assert head.error(d) == pytest.approx(np.hypot(yaw, pitch), rel=0.1)
    for _ in range(250):                             # 0.5 s at 2 ms
        cmd = head.step(d, gaze)
    assert head.error(d) < 2.0, head.error(d)        # issue 4's bar
    assert abs(head_roll(body, d)) < 2.0
    np.testing.assert_array_equal(d.ctrl[others], ctrl_others)   # only the neck's muscles
    assert cmd.solution.relative_residual < 0.05


def test_the_turn_is_the_muscles_doing(body):
    start_upright(body)
    m, d = body.model, body.data
    head = HeadController(body)
    head.aim(d, gaze_direction(body, 30.0, 0.0))
    for _ in range(250):                             # the tone alone, no controller
        mujoco.mj_step(m, d)
    assert head.error(d) > 25.0


def test_head_holds_the_gaze_and_stays_upright_without_target(body):
    start_upright(body)
    m, d = body.model, body.data
    head = HeadController(body)
    for _ in range(500):                             # 1 s without a target
        head.step(d)
    assert head.error(d) < 0.5 and abs(head_roll(body, d)) < 0.5
    gaze = gaze_direction(body, -30.0, -10.0)
    errors = []
    for _ in range(1000):
        head.step(d, gaze)
        errors.append(head.error(d))
    assert max(errors[249:]) < 2.0, max(errors[249:])   # reached by 0.5 s, held to 2 s


def test_trials_report(body):
    report = head_turn_trials(body, n=2, seed=3, hold_s=0.2)
    s = report.summary()
    assert s["trials"] == 2 and len(report.curves[0]) == 35   # 350 steps, every 10th kept
    assert report.yaw[0] == pytest.approx(np.random.default_rng(3).uniform(-40, 40))
    assert all(e < 2.5 for e in report.error_turn), report.error_turn
    assert "HeadTurnReport(2 trials" in repr(report) and report._repr_png_()[:4] == b"\x89PNG"


def test_cli(tmp_path, capsys):
    out = tmp_path / "head.json"
    assert main(["body", "head-turn", "--trials", "1", "--hold", "0.05", "--json", str(out)]) == 0
    summary = json.loads(out.read_text())
    assert summary["trials"] == 1 and len(summary["error_turn_deg"]) == 1
    assert "HeadTurnReport" in capsys.readouterr().out


def test_bad_targets_are_one_line(body):
    head = HeadController(body)
    d = body.data
    for bad, word in (([0, 0, 0], "not all zero"), ([1.0, np.nan, 0], "3 finite"), ([1, 2], "3 finite"),
                      (gaze_direction(body, 60, 0), "outside the neck's range"),
                      (gaze_direction(body, 0, -35), "outside the neck's range")):
        with pytest.raises(BiolabError, match=word) as err:
            head.control(d, bad)
        assert "\n" not in str(err.value)
    with pytest.raises(BiolabError, match="omega"):
        HeadController(body, omega=0)
    with pytest.raises(BiolabError, match="every"):
        HeadController(body, every=0)
    with pytest.raises(BiolabError, match="n="):
        head_turn_trials(body, n=0)
