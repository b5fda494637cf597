"""The Gymnasium cannon environment: checker, the eyes' action against the live ball in the
ONVs, determinism, how episodes end and score, and one-line errors."""

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import biolab.envs  # noqa: F401  (registers biolab/Cannon-v0)
from biolab.cannon.perception import OracleFoveation
from biolab.errors import BiolabError


@pytest.fixture(scope="module")
def env(rgb_module):
    e = gymnasium.make("biolab/Cannon-v0", render_mode="rgb_array")
    yield e.unwrapped
    e.close()


def hold(env) -> np.ndarray:
    """The action that keeps the eyes still and every limb at its holding activations."""
    act = np.concatenate([env.arena.hold[name] for name in ("left_arm", "right_arm", "left_leg", "right_leg")])
    return np.r_[np.zeros(4), act].astype(np.float32)


def test_check_env_passes(env):
    with pytest.warns(UserWarning, match="infinity"):  # unbounded joint velocities and ONVs
        check_env(env)


def test_the_eyes_action_foveates_the_live_ball(env):
    """Pursuit by exact rotations keeps the ball within 5° of both foveas; eyes held still lose it."""
    retina = env.body.eyes()[0].retina
    central = np.flatnonzero(np.linalg.norm(retina.xy, axis=1) < np.radians(5.0) * 12.0)   # ψ < 5°
    oracle = OracleFoveation(env.body)

    def red_near_fovea(obs, key):
        rgb = obs[key].reshape(3, -1)[:, central]
        return float((rgb[0] - rgb[1:].max(axis=0)).max())

    seen = {}
    for pursue in (True, False):
        obs, info = env.reset(seed=3)
        assert env.observation_space.contains(obs)
        assert obs["onv_left"].shape == (10_800,) and obs["activations"].shape == (206,)
        for _ in range(6):
            action = hold(env)
            if pursue:
                action[:4] = np.clip(oracle(None).ravel() / env.max_saccade, -1, 1)
            obs, reward, terminated, truncated, info = env.step(action)
        seen[pursue] = [red_near_fovea(obs, key) for key in ("onv_left", "onv_right")]
    assert min(seen[True]) > 0.2 and max(seen[False]) < 0.05, seen
    image = env.render()
    assert image.shape == (128, 256, 3) and image.dtype == np.uint8


def test_same_seed_same_episode_and_it_ends(env):
    runs = []
    for _ in range(2):
        env.reset(seed=7)
        steps, done = [], False
        while not done:
            obs, reward, terminated, truncated, info = env.step(hold(env))
            steps.append((reward, info["touched"], obs["onv_left"].sum()))
            done = terminated or truncated
        runs.append(steps)
    assert runs[0] == runs[1]
    reward, touched, _ = runs[0][-1]
    limb = touched in ("left_arm", "right_arm", "left_leg", "right_leg")
    bad = touched in ("head", "neck", "torso")
    assert reward == pytest.approx(1.0 * limb - 1.0 * bad, abs=0.02)
    assert len(runs[0]) <= 1 + (env.shot.flight_time + env.after_s) / 0.02


def test_bad_action_is_one_line(env):
    env.reset(seed=0)
    with pytest.raises(BiolabError, match="4 eye rotations"):
        env.step(np.zeros(3))
