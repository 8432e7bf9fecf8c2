"""The vector environment: Gymnasium's vector contract, seeds, copies, autoreset, errors."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import locotouch

N = 4


def scripted(k: int, n: int) -> np.ndarray:
    """The scripted actions of `locotouch-env`'s `rollout_trace` example (exact in f32)."""
    i = np.arange(n)[:, None]
    j = np.arange(12)[None, :]
    m = ((7 * k + 3 * i + 5 * j) % 11).astype(np.float32) - np.float32(5.0)
    return (m * np.float32(0.1)).astype(np.float32)


def rollout(env: locotouch.VectorEnv, steps: int, dtype: type = np.float32) -> list[tuple]:
    out = []
    for k in range(1, steps + 1):
        obs, r, te, tr, info = env.step(scripted(k, env.num_envs).astype(dtype))
        out.append((obs["actor"].copy(), obs["critic"].copy(), r.copy(), te.copy(), tr.copy()))
    return out


def test_spaces_metadata_and_shapes():
    env = locotouch.VectorEnv(N, preset="student", seed=1)
    assert env.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    obs, info = env.reset()
    assert set(obs) == {"actor", "critic", "proprio", "tactile"}
    assert obs["actor"].shape == (N, 348) and obs["proprio"].shape == (N, 270)
    assert obs["tactile"].shape == (N, 2, 17, 13)
    assert obs in env.observation_space
    assert env.single_action_space.shape == (12,)
    assert env.action_space.shape == (N, 12)
    obs, r, te, tr, info = env.step(np.zeros((N, 12), np.float32))
    assert obs in env.observation_space
    assert r.dtype == np.float32 and r.shape == (N,)
    assert te.dtype == np.bool_ and tr.dtype == np.bool_
    # proprio is the actor input's first block.
    np.testing.assert_array_equal(obs["proprio"], obs["actor"][:, :270])
    env.close()


def test_privileged_group_is_the_critics_tail():
    env = locotouch.VectorEnv(2, config={"observations": {"critic_privileged": True}})
    obs, _ = env.reset()
    assert obs["privileged"].shape == (2, 16)
    assert obs["critic"].shape == (2, 348 + 16)
    np.testing.assert_array_equal(obs["privileged"], obs["critic"][:, -16:])


def test_reward_terms_add_up_to_the_reward():
    env = locotouch.VectorEnv(N, seed=3)
    env.reset()
    for k in range(1, 20):
        _, r, _, _, info = env.step(scripted(k, N))
        total = sum(v.astype(np.float64) for v in info["reward_terms"].values())
        np.testing.assert_allclose(total, r, rtol=1e-4, atol=1e-5)
    assert len(info["reward_terms"]) == 23 and "track_lin_vel_xy" in info["reward_terms"]


def test_the_same_seed_gives_the_same_run_whatever_the_threads():
    a = rollout(locotouch.VectorEnv(N, seed=7, num_threads=1), 40)
    b = rollout(locotouch.VectorEnv(N, seed=7, num_threads=2), 40)
    c = rollout(locotouch.VectorEnv(N, seed=8, num_threads=1), 40)
    for x, y in zip(a, b):
        for u, v in zip(x, y):
            np.testing.assert_array_equal(u, v)
    assert any(not np.array_equal(x[0], y[0]) for x, y in zip(a, c))


def test_reset_with_a_seed_rebuilds_the_run():
    env = locotouch.VectorEnv(N, seed=5)
    first = rollout(env, 15)
    env.reset(seed=5)
    again = rollout(env, 15)
    for x, y in zip(first, again):
        for u, v in zip(x, y):
            np.testing.assert_array_equal(u, v)
    with pytest.raises(TypeError, match="one int"):
        env.reset(seed=[1, 2, 3, 4])


def test_no_copies_by_default_and_fresh_arrays_with_copy():
    env = locotouch.VectorEnv(2)
    o1, *_ = env.step(np.zeros((2, 12), np.float32))
    o2, *_ = env.step(np.zeros((2, 12), np.float32))
    assert o1["actor"] is o2["actor"]  # the environment's own buffer, rewritten in place
    assert np.shares_memory(o1["proprio"], o2["actor"])
    env = locotouch.VectorEnv(2, copy=True)
    o1, *_ = env.step(np.zeros((2, 12), np.float32))
    o2, *_ = env.step(np.zeros((2, 12), np.float32))
    assert not np.shares_memory(o1["actor"], o2["actor"])


def test_same_step_autoreset_reports_the_final_observation():
    # 0.2 s episodes: 10 policy steps, then the time limit.
    env = locotouch.VectorEnv(N, config={"episode_length_s": 0.2}, seed=2)
    env.reset()
    last = None
    for k in range(1, 11):
        obs, r, te, tr, info = env.step(np.zeros((N, 12), np.float32))
        if k < 10:
            assert "final_obs" not in info or not info["_final_obs"].all()
            last = obs["actor"].copy()
    ended = te | tr
    assert ended.all(), (te, tr)
    assert info["_final_obs"].all()
    assert set(info["episode_steps"][tr]) == {10}
    # The final observation is the old episode's next one, the row the new episode's first.
    final = np.stack([f["actor"] for f in info["final_obs"]])
    assert not np.array_equal(final, obs["actor"])
    assert not np.array_equal(final, last)
    np.testing.assert_array_equal(final, env.final_observations()["actor"])


def test_failures_carry_their_cause():
    env = locotouch.VectorEnv(8, seed=11)
    env.reset()
    rng = np.random.default_rng(0)
    seen = 0
    for _ in range(150):
        a = rng.uniform(-20, 20, size=(8, 12)).astype(np.float32)
        _, _, te, tr, info = env.step(a)
        causes = np.stack(list(info["termination"].values()))
        # Exactly one cause per failed episode, none elsewhere.
        np.testing.assert_array_equal(causes.sum(axis=0), te.astype(int))
        np.testing.assert_array_equal(info["_termination"], te)
        seen += int(te.sum())
    assert seen > 0, "flailing robots should fall within 3 s"


def test_bad_actions_raise_and_leave_the_environment_as_it_was():
    env = locotouch.VectorEnv(N, seed=9)
    ref = locotouch.VectorEnv(N, seed=9)
    with pytest.raises(ValueError, match=r"shape \(4, 11\)"):
        env.step(np.zeros((N, 11), np.float32))
    with pytest.raises(TypeError, match="dtype int64"):
        env.step(np.zeros((N, 12), np.int64))
    bad = scripted(1, N)
    bad[2, 5] = np.nan
    with pytest.raises(ValueError, match=r"environment 2 of 4, joint 5"):
        env.step(bad)
    with pytest.raises(ValueError, match="not finite|inf"):
        env.step(np.full((N, 12), 1e300))  # float64 that overflows float32
    # float64 actions are accepted (rounded to float32, exactly here).
    a = rollout(env, 10, dtype=np.float64)
    b = rollout(ref, 10)
    for x, y in zip(a, b):
        for u, v in zip(x, y):
            np.testing.assert_array_equal(u, v)


def test_a_closed_environment_raises():
    env = locotouch.VectorEnv(2)
    env.close()
    assert env.closed
    with pytest.raises(locotouch.ClosedError):
        env.step(np.zeros((2, 12), np.float32))
    with pytest.raises(locotouch.ClosedError):
        env.reset()
    env.close()  # twice is fine


def test_configs_are_checked_with_the_fields_name():
    with pytest.raises(locotouch.ConfigError, match="unknown field `no_such_field`"):
        locotouch.VectorEnv(1, config={"no_such_field": 1})
    with pytest.raises(locotouch.ConfigError, match="observation.history"):
        locotouch.VectorEnv(1, config={"observation": {"history": "six"}})
    with pytest.raises(locotouch.ConfigError, match="unknown preset `walker`"):
        locotouch.VectorEnv(1, preset="walker")
    with pytest.raises(locotouch.ConfigError):
        locotouch.VectorEnv(1, config="{not json")
    with pytest.raises(ValueError, match="num_envs"):
        locotouch.VectorEnv(0)
    # A JSON text and a dict are the same configuration; nested dicts merge key by key.
    cfg = locotouch.resolve_config("teacher", {"commands": {"max_range": [0.5, 0.2, 0.3]}})
    assert cfg["commands"]["max_range"] == [0.5, 0.2, 0.3]
    assert cfg["commands"]["standing_share"] == locotouch.default_config("teacher")["commands"]["standing_share"]
    assert set(locotouch.presets()) >= {"teacher", "student", "locomotion"}


def test_commands_can_be_scripted():
    env = locotouch.VectorEnv(2, seed=0)
    env.set_commands(np.array([[0.3, 0.0, 0.0], [0.0, 0.1, 0.2]], np.float32))
    np.testing.assert_allclose(env.commands(), [[0.3, 0.0, 0.0], [0.0, 0.1, 0.2]])
    with pytest.raises(ValueError, match=r"\(2, 3\)"):
        env.set_commands(np.zeros((3, 3), np.float32))
