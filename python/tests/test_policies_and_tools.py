"""The shipped policies from Python, and the notebook functions."""

from __future__ import annotations

import numpy as np
import pytest

import locotouch


@pytest.fixture(scope="module")
def teacher(tmp_path_factory):
    return locotouch.shipped_policy("teacher", dir=tmp_path_factory.mktemp("models"))


def test_the_shipped_teacher_succeeds_in_the_papers_protocol(teacher):
    table = locotouch.evaluate(teacher, trajectories=16, worlds=16, seed=777)
    # 99-100 % measured on 8,000 trajectories a task; a floor that 4 failures in 16 still pass.
    assert all(v >= 75.0 for v in table["row"]), table["row"]
    assert table["config"]["trajectories"] == 16
    assert table["balance"]["trajectories"] == 16


def test_the_teacher_carries_the_object_in_a_vector_env(teacher):
    env = locotouch.VectorEnv(8, config=teacher.env_config, seed=3)
    obs, _ = env.reset()
    failed = 0
    for _ in range(150):  # 3 s
        obs, r, te, tr, info = env.step(teacher.act(**teacher.inputs(obs)))
        failed += int(te.sum())
    assert failed <= 1, info["termination"]


def test_the_shipped_student_reads_the_skin(tmp_path):
    student = locotouch.shipped_policy("student", dir=tmp_path)
    assert student.kind == "student"
    env = locotouch.VectorEnv(4, config=student.env_config, seed=0)
    obs, _ = env.reset()
    start = np.ones(4, dtype=bool)
    for _ in range(20):
        a = student.act(**student.inputs(obs), episode_start=start)
        assert a.shape == (4, 12) and np.isfinite(a).all()
        obs, _, te, tr, _ = env.step(a)
        start = te | tr
    with pytest.raises(ValueError, match="tactile"):
        student.act(obs["actor"])


def test_networks_trained_elsewhere_are_saved_as_a_model_directory(teacher, tmp_path):
    import json

    safetensors = pytest.importorskip("safetensors.numpy")
    src = teacher.dir
    recipe = json.loads((src / "config.json").read_text())
    tensors = {
        k: v
        for k, v in safetensors.load_file(str(src / "ppo_last.safetensors")).items()
        if k.startswith(("actor.", "critic.")) or k == "log_std"
    }
    out = locotouch.save_actor_critic(tmp_path / "copy", recipe, tensors, "a test")
    copy = locotouch.load_policy(out)
    obs = np.random.default_rng(0).standard_normal((5, recipe["policy"]["obs_dim"]))
    obs = obs.astype(np.float32)
    assert np.array_equal(copy.act(obs), teacher.act(obs))
    # A tensor of the wrong shape is refused when the directory is loaded.
    tensors["actor.0.weight"] = tensors["actor.0.weight"][:, :-1]
    bad = locotouch.save_actor_critic(tmp_path / "bad", recipe, tensors, "a test")
    with pytest.raises((OSError, ValueError, RuntimeError)):
        locotouch.load_policy(bad)


def test_a_model_directory_that_is_not_one_raises(tmp_path):
    with pytest.raises(OSError, match="config.json"):
        locotouch.load_policy(tmp_path)


def test_the_tactile_map_of_a_cylinder_across_the_back():
    # A 1 kg cylinder (r = 5 cm, 30 cm long) 1 cm ahead of centre: the Rust quick start.
    bits, forces, info = locotouch.tactile_map(
        {"shape": "cylinder", "radius": 0.05, "length": 0.30},
        [0.01, 0.0, 0.143, 1.0, 0.0, 0.0, 0.0],
        1.0,
    )
    assert bits.shape == (17, 13) and bits.dtype == np.bool_
    assert int(bits.sum()) == 26
    assert abs(info["load_n"] - 9.81) < 1e-6
    # The map is the forces over the threshold (expanded footprints overlap: the forces add
    # up to more than the load).
    assert (forces >= 0).all() and forces[~bits].max() < forces[bits].min()
    with pytest.raises(locotouch.ConfigError, match="shape"):
        locotouch.tactile_map({"shape": "torus"}, [0, 0, 0.1, 1, 0, 0, 0], 1.0)


def test_f_sym_and_the_gait_reward():
    # The Rust quick start's values.
    np.testing.assert_allclose(locotouch.f_sym(0.1, 0.21, 0.2), 0.4, atol=1e-12)
    np.testing.assert_allclose(locotouch.f_sym([0.24, 0.1], 0.21, 0.2), [0.0, 0.4], atol=1e-12)
    reward = locotouch.GaitReward()
    last = None
    for step in range(150):
        for sub in range(4):
            t = (step * 4 + sub) * 0.005
            phase = int(t / 0.2) % 2 == 0
            reward.advance([phase, not phase, not phase, phase], 0.005)
        last = reward.evaluate([0.3, 0.0, 0.0])
    assert all(abs(m - 0.2) <= 0.0051 for m in reward.memory_s)
    assert last["lateral"] == 1.0
    with pytest.raises(locotouch.ConfigError, match="no_such"):
        locotouch.GaitReward({"no_such": 1})


def sliding_cylinder(frames: int, rate_hz: float):
    """A cylinder rolling back and forth across the back, its maps from the tactile model."""
    shape = {"shape": "cylinder", "radius": 0.05, "length": 0.3}
    t = np.arange(frames) / rate_hz
    x = 0.08 * np.sin(2 * np.pi * 0.25 * t)
    y = 0.02 * np.sin(2 * np.pi * 0.4 * t)
    poses = np.stack([x, y, np.full_like(x, 0.143), np.ones_like(x), 0 * x, 0 * x, 0 * x], axis=1)
    maps = np.stack([locotouch.tactile_map(shape, p, 1.0)[0] for p in poses])
    header = {"sensor": "go1_back_17x13", "object": shape, "mass_kg": 1.0, "rate_hz": rate_hz}
    return header, {"t_s": t, "object_in_base": poses, "taxels": maps}


def test_a_recording_round_trips(tmp_path):
    header, cols = sliding_cylinder(50, 100.0)
    cols["cmd"] = np.tile([0.2, 0.0, 0.0], (50, 1))
    cols["cmd"][10] = np.nan  # frame 10 has no command
    path = tmp_path / "r.jsonl"
    assert locotouch.write_recording(path, header, cols) == 50
    h, back = locotouch.read_recording(path)
    assert h["rate_hz"] == 100.0 and h["object"]["shape"] == "cylinder"
    np.testing.assert_array_equal(back["taxels"], cols["taxels"])
    np.testing.assert_allclose(back["object_in_base"], cols["object_in_base"])
    assert not back["cmd_present"][10] and back["cmd_present"].sum() == 49
    assert "q" not in back
    (tmp_path / "bad.jsonl").write_text('{"format": "something else"}\n')
    with pytest.raises(ValueError, match="line 1"):
        locotouch.read_recording(tmp_path / "bad.jsonl")


def test_the_diagnosis_names_a_dead_row_in_a_recording(tmp_path):
    header, cols = sliding_cylinder(400, 100.0)
    cols["taxels"][:, 8, :] = False  # row 9 (1-based) reads nothing
    path = tmp_path / "dead_row.jsonl"
    locotouch.write_recording(path, header, cols)
    report = locotouch.diagnose(path, config={"bootstrap": 10, "calibrate": False})
    assert report["effects"] == [{"name": "dead_row", "parameters": {"row": 9}}], report["effects"]
    assert report["gap_after"] < report["gap_before"]
