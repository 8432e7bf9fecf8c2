"""One robot as a `gymnasium.Env`: Gymnasium's own checker, registration, determinism."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import locotouch


def test_gymnasiums_env_checker_passes():
    env = gym.make("locotouch/Transport-v0")
    check_env(env.unwrapped, skip_render_check=True)
    tactile = gym.make("locotouch/TransportTactile-v0")
    check_env(tactile.unwrapped, skip_render_check=True)


def test_make_takes_a_config_and_runs_an_episode_to_its_end():
    env = gym.make("locotouch/Transport-v0", config={"episode_length_s": 0.1})
    obs, info = env.reset(seed=3)
    assert obs in env.observation_space
    for k in range(5):
        obs, r, te, tr, info = env.step(np.zeros(12, np.float32))
        assert isinstance(r, float)
    assert tr and not te
    assert info["episode_steps"] == 5 and info["termination"] is None
    obs, _ = env.reset()
    assert obs in env.observation_space


def test_the_same_seed_gives_the_same_episode():
    def run(seed: int) -> list[np.ndarray]:
        env = locotouch.TransportEnv(seed=0)
        obs, _ = env.reset(seed=seed)
        out = [obs["actor"]]
        rng = np.random.default_rng(1)
        for _ in range(20):
            obs, *_ = env.step(rng.uniform(-1, 1, 12).astype(np.float32))
            out.append(obs["actor"])
        return out

    for a, b in zip(run(4), run(4)):
        np.testing.assert_array_equal(a, b)


def test_make_vec_builds_the_rust_vector_env():
    envs = gym.make_vec("locotouch/Transport-v0", num_envs=3, vectorization_mode="vector_entry_point")
    assert isinstance(envs.unwrapped, locotouch.VectorEnv)
    obs, _ = envs.reset(seed=1)
    assert obs["actor"].shape == (3, 348)
    envs.close()


def test_bad_input_raises():
    env = locotouch.TransportEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(11,\)"):
        env.step(np.zeros(11, np.float32))
    with pytest.raises(ValueError, match="joint 3"):
        a = np.zeros(12, np.float32)
        a[3] = np.inf
        env.step(a)
    env.step(np.zeros(12, np.float32))  # still usable
    env.close()
    with pytest.raises(locotouch.ClosedError):
        env.step(np.zeros(12, np.float32))
