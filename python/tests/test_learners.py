"""rsl_rl and Stable-Baselines3 train on the wrappers (skipped where PyTorch is absent: CI does
not install it; run by hand with `pip install "./python[rsl_rl,sb3]"`)."""

from __future__ import annotations

import numpy as np
import pytest

import locotouch

torch = pytest.importorskip("torch")


def rsl_rl_cfg() -> dict:
    """A small PPO run of rsl_rl 3.x+ (the runner's dict configuration)."""
    return {
        "num_steps_per_env": 8,
        "save_interval": 1000,
        "obs_groups": {"actor": ["actor"], "critic": ["critic"]},
        "algorithm": {
            "class_name": "PPO",
            "num_learning_epochs": 1,
            "num_mini_batches": 2,
            "learning_rate": 1e-3,
        },
        "actor": {
            "class_name": "MLPModel",
            "hidden_dims": [64, 64],
            "activation": "elu",
            "distribution_cfg": {"class_name": "GaussianDistribution", "init_std": 1.0},
        },
        "critic": {"class_name": "MLPModel", "hidden_dims": [64, 64], "activation": "elu"},
    }


def test_rsl_rl_steps_and_learns_on_the_wrapper():
    pytest.importorskip("tensordict")
    pytest.importorskip("rsl_rl")
    from rsl_rl.runners import OnPolicyRunner

    from locotouch.rsl_rl import RslRlVecEnv

    env = RslRlVecEnv(locotouch.VectorEnv(8, preset="teacher", config={"episode_length_s": 0.3}, seed=0))
    obs = env.get_observations()
    assert obs["actor"].shape == (8, 348) and obs["critic"].shape == (8, 348)
    obs2, rew, dones, extras = env.step(torch.zeros(8, 12))
    assert rew.shape == (8,) and dones.shape == (8,)
    assert extras["time_outs"].dtype == torch.bool
    assert "/reward/track_lin_vel_xy" in extras["log"]
    # The returned tensors are copies: the next step does not rewrite them.
    before = obs2["actor"].clone()
    env.step(torch.zeros(8, 12))
    assert torch.equal(before, obs2["actor"])
    # init_at_random_ep_len moves the environments' episode steps.
    env.episode_length_buf = torch.tensor([3, 0, 1, 2, 4, 5, 6, 7])
    assert env.episode_length_buf.tolist() == [3, 0, 1, 2, 4, 5, 6, 7]
    runner = OnPolicyRunner(env, rsl_rl_cfg(), log_dir=None, device="cpu")
    runner.learn(num_learning_iterations=2, init_at_random_ep_len=True)
    assert runner.current_learning_iteration >= 1


def test_sb3_ppo_learns_on_the_wrapper():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_checker import check_env  # noqa: F401 (single envs only)

    from locotouch.sb3 import Sb3VecEnv

    env = Sb3VecEnv(locotouch.VectorEnv(4, preset="teacher", config={"episode_length_s": 0.1}, seed=0))
    obs = env.reset()
    assert obs.shape == (4, 348)
    env.step_async(np.zeros((4, 12), np.float32))
    for _ in range(5):
        obs, rew, dones, infos = env.step(np.zeros((4, 12), np.float32))
    assert dones.all()
    assert all(i["TimeLimit.truncated"] and i["terminal_observation"].shape == (348,) for i in infos)
    assert all(i["episode"]["l"] == 5 for i in infos)
    model = PPO("MlpPolicy", env, n_steps=16, batch_size=32, n_epochs=1, verbose=0, seed=0)
    model.learn(total_timesteps=128)
