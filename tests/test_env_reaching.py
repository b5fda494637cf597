"""The Gymnasium reaching environment: checker, the real ONV path, determinism, the teacher's
controls through the action space against the teacher's own episode."""

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import biolab.envs  # noqa: F401  (registers biolab/Reaching-v0)
from biolab.control import MinimumJerk, Teacher
from biolab.envs import ReachingEnv
from biolab.errors import BiolabError
from biolab.reaching import run_reach, show_target


@pytest.fixture(scope="module")
def env(rgb_module):
    e = gymnasium.make("biolab/Reaching-v0", render_mode="rgb_array")
    yield e.unwrapped
    e.close()


def fovea_rgb(env, obs, key):
    retina = env.body.eyes()[0 if key == "onv_left" else 1].retina
    centre = np.argsort(np.linalg.norm(retina.xy, axis=1))[:20]
    return obs[key].reshape(3, -1)[:, centre].mean(axis=1)


def test_check_env_passes(env):
    # the default observation renders both retinas of the live body scene every step
    with pytest.warns(UserWarning, match="infinity"):  # unbounded joint velocities and ONVs
        check_env(env)


def test_onvs_see_the_target_sphere(env):
    obs, info = env.reset(seed=1)  # a target within the eyes' range (seed 0's is 52° to the left: beyond 50°)
    for eye in env.body.eyes():
        np.testing.assert_allclose(eye.angles_to(info["target"]), (eye.theta, eye.phi), atol=1e-6)
    assert env.observation_space.contains(obs)
    assert obs["onv_left"].shape == (10_800,) and obs["activations"].shape == (63,)
    # the eyes turned to the target at reset: both foveas see the red sphere
    for key in ("onv_left", "onv_right"):
        rgb = fovea_rgb(env, obs, key)
        assert rgb[0] > 2 * rgb[1:].max()
    # ... and not once the sphere is moved away (the same eyes, the same scene otherwise)
    show_target(env.body, info["target"] + [0.0, 0.0, 3.0])
    away = env._observe()
    for key in ("onv_left", "onv_right"):
        rgb = fovea_rgb(env, away, key)
        assert not rgb[0] > 2 * rgb[1:].max()
    image = env.render()
    assert image.shape == (128, 256, 3) and image.dtype == np.uint8


def test_same_seed_same_episode(env):
    actions = np.random.default_rng(0).uniform(0, 1, size=(3, env.action_space.shape[0])).astype(np.float32)
    runs = []
    for _ in range(2):
        obs, info = env.reset(seed=5)
        steps = [env.step(a) for a in actions]
        runs.append((obs, info["target"], [s[0] for s in steps], [s[1] for s in steps]))
    for key in runs[0][0]:
        np.testing.assert_array_equal(runs[0][0][key], runs[1][0][key])
        np.testing.assert_array_equal(runs[0][2][-1][key], runs[1][2][-1][key])
    assert runs[0][3] == runs[1][3]
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
    other, info = env.reset(seed=6)
    assert not np.array_equal(info["target"], runs[0][1])
    # the controls act on the complex: held full on, the arm moves away from where it started
    assert np.abs(runs[0][2][-1]["joints"] - runs[0][0]["joints"]).max() > 1e-3


def test_teacher_controls_through_the_action_space():
    env = ReachingEnv(onv=False, discrepancy=True, frame_skip=1, max_steps=250)
    obs, info = env.reset(seed=3)  # a 33 cm reach
    m, d, g = env.body.model, env.body.data, env.complex
    reach = env.reach
    start = d.site_xpos[g.end_effector_site].copy()
    teacher = Teacher(m, g.actuators, g.joints, g.end_effector_site, rest=d.qpos[m.jnt_qposadr[g.joints]].copy())
    path = MinimumJerk(start, reach.target, 0.4)
    for k in range(250):
        obs, reward, terminated, truncated, info = env.step(teacher.command(d, *path.at(k * m.opt.timestep)).ctrl)
        assert not terminated
    assert truncated and info["distance"] == pytest.approx(np.linalg.norm(obs["discrepancy"]), rel=1e-5)
    # the same reach by the teacher driving the simulation itself (Teacher.step): the same motion
    episode = run_reach(env.body, reach, duration=0.4, settle=0.5)
    assert info["distance"] == pytest.approx(episode.final_error, abs=1e-6)
    assert info["distance"] < 0.03 < 0.1 * episode.start_distance
    # doing nothing does not reach
    env.reset(seed=3)
    for _ in range(250):
        *_, info = env.step(np.zeros(env.action_space.shape, np.float32))
    assert info["distance"] > 0.8 * episode.start_distance
    env.close()


@pytest.mark.parametrize("options, word", [
    ({"group": "neck"}, "neck"), ({"onv": False}, "discrepancy"), ({"spp": 0}, "spp"),
    ({"frame_skip": 0}, "frame_skip"), ({"max_steps": 0}, "max_steps"), ({"effort_weight": -1}, "effort_weight"),
    ({"render_mode": "human"}, "render_mode"),
])
def test_bad_options_are_one_line_errors(options, word):
    with pytest.raises(BiolabError) as err:
        ReachingEnv(**options)
    assert word in str(err.value) and "\n" not in str(err.value)


def test_bad_actions(env):
    env.reset(seed=0)
    with pytest.raises(BiolabError, match="action"):
        env.step(np.zeros(3))
    with pytest.raises(BiolabError, match="action"):
        env.step(np.full(env.action_space.shape, np.nan))
    env.reset(seed=0)
