"""Our PPO and the student's DAgger on Ray: a local two-node cluster on 127.0.0.1 (see
conftest.ray_cluster)."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import time

import numpy as np
import pytest

pytest.importorskip("ray")

import locotouch  # noqa: E402
from locotouch import _locotouch as native  # noqa: E402
from locotouch.distributed import (  # noqa: E402
    DistributedDagger,
    DistributedPpo,
    distill_recipe,
    ppo_recipe,
)

from conftest import ROOT, rust_example  # noqa: E402

ENVS, STEPS = 4, 8


def small_recipe(seed: int = 3) -> dict:
    return ppo_recipe(
        "teacher",
        train_env={"envs": ENVS, "seed": seed},
        policy={"seed": seed, "actor_hidden": [64, 32], "critic_hidden": [64, 32]},
        ppo={"steps_per_env": STEPS},
    )


def deterministic(figures) -> dict:
    return {k: v for k, v in figures if not k.startswith("time/")}


def same_figures(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(
        (np.isnan(a[k]) and np.isnan(b[k])) or a[k] == b[k] for k in a
    )


def assert_same_run(logs: list, weights, reference, rust_dir, checkpoint: str, keep) -> None:
    """`logs` and `weights` are the Rust run's in `rust_dir`: its checkpoint's weights (read by
    `reference`, a learner) and every figure of its CSV that `keep` keeps, to the bit (the CSV
    leaves NaN cells out)."""
    reference.restore(str(rust_dir / checkpoint))
    assert np.array_equal(weights, reference.weights())
    rust_logs = native.read_training_logs(str(rust_dir / "training.csv"))
    assert [l["total_steps"] for l in logs] == [l["total_steps"] for l in rust_logs]
    for ours, theirs in zip(logs, rust_logs):
        a, b = keep(ours["figures"]), keep(theirs["figures"])
        assert b and all(a[k] == v for k, v in b.items()), (a, b)


def test_the_cluster_lives_on_the_loopback_interface(ray_cluster):
    import ray

    nodes = [n for n in ray.nodes() if n["Alive"]]
    assert len(nodes) == 2
    assert {n["NodeManagerAddress"] for n in nodes} == {"127.0.0.1"}


def test_recipes_are_checked_by_the_rust_structs():
    recipe = small_recipe()
    assert recipe["policy"]["obs_dim"] > 0 and recipe["policy"]["actions"] == 12
    with pytest.raises(locotouch.ConfigError, match="ppo"):
        ppo_recipe("teacher", ppo={"step_per_env": 8})
    with pytest.raises(locotouch.ConfigError, match="unknown task"):
        ppo_recipe("walking")


def test_one_worker_is_the_in_process_trainer_bit_for_bit(ray_cluster, tmp_path):
    rust = tmp_path / "rust"
    subprocess.run(
        [str(rust_example("train")), "--task", "teacher", "--envs", str(ENVS),
         "--steps-per-env", str(STEPS), "--iterations", "3", "--seed", "3", "--threads", "1",
         "--out", str(rust)],
        check=True,
        capture_output=True,
    )
    recipe = json.loads((rust / "config.json").read_text())
    run = DistributedPpo(recipe, tmp_path / "ray", num_workers=1)
    logs = run.train(3)
    run.close()
    reference = native.NativePpoLearner(json.dumps(recipe))
    assert_same_run(
        logs, run.learner.weights(), reference, rust, "ppo_last.safetensors", deterministic
    )


def test_a_fixed_seed_and_worker_count_give_the_same_run(ray_cluster, tmp_path):
    runs = []
    for name in ("a", "b"):
        run = DistributedPpo(small_recipe(), tmp_path / name, num_workers=2)
        logs = run.train(2)
        runs.append((run.learner.weights(), [deterministic(l["figures"]) for l in logs]))
        run.close()
    (wa, fa), (wb, fb) = runs
    assert np.array_equal(wa, wb)
    assert all(same_figures(x, y) for x, y in zip(fa, fb))
    # Another seed is another run.
    other = DistributedPpo(small_recipe(seed=4), tmp_path / "c", num_workers=2)
    other.train(1)
    other.close()
    assert not np.array_equal(other.learner.weights(), wa)


def test_workers_are_placed_on_both_nodes(ray_cluster, tmp_path):
    import ray

    # Three one-CPU workers on nodes of 1 and 2 CPUs: Ray must use both.
    run = DistributedPpo(small_recipe(), tmp_path / "run", num_workers=3)
    run.train(1)
    nodes = ray.get([w.node.remote() for w in run.workers])
    run.close()
    assert len(set(nodes)) == 2


def test_a_killed_worker_is_replaced_and_no_sample_is_lost_or_counted_twice(
    ray_cluster, tmp_path
):
    run = DistributedPpo(small_recipe(), tmp_path / "run", num_workers=2)
    before = run.worker_pids()

    def kill_worker_0(iteration, workers):
        if iteration == 1:
            time.sleep(0.2)  # its collection under way
            os.kill(before[0], signal.SIGKILL)

    logs = run.train(3, on_collect=kill_worker_0)
    after = run.worker_pids()
    run.close()
    assert after[0] != before[0] and after[1] == before[1]
    assert [l["iteration"] for l in logs] == [0, 1, 2]
    per_iteration = 2 * ENVS * STEPS
    assert [l["total_steps"] for l in logs] == [per_iteration * (i + 1) for i in range(3)]
    assert run.total_steps == 3 * per_iteration


def test_a_run_resumes_from_its_checkpoint(ray_cluster, tmp_path):
    out = tmp_path / "run"
    run = DistributedPpo(small_recipe(), out, num_workers=2, save_every=1)
    run.train(2)
    weights = run.learner.weights()
    run.close()
    with pytest.raises(FileExistsError):
        DistributedPpo(small_recipe(), out, num_workers=2)
    resumed = DistributedPpo.resume(out, num_workers=2, save_every=1)
    assert resumed.iteration == 2 and resumed.total_steps == 2 * 2 * ENVS * STEPS
    assert np.array_equal(resumed.learner.weights(), weights)
    logs = resumed.train(1)
    resumed.close()
    assert [l["iteration"] for l in logs] == [2]
    assert len(native.read_training_logs(str(out / "training.csv"))) == 3
    assert (out / "ppo_3.safetensors").is_file() and (out / "training.png").is_file()
    # The run directory is a model directory.
    policy = locotouch.load_policy(out)
    obs = np.zeros((2, small_recipe()["policy"]["obs_dim"]), np.float32)
    assert policy.act(obs).shape == (2, 12)


# The student's DAgger: 4 worlds a worker (10 s episodes: the first complete at 2,000 steps).
TEACHER = ROOT / "models" / "teacher_warm"
TIMED = {"collect_s", "train_s", "train_us_per_step"}


def small_distill(seed: int = 3, iterations: int = 1) -> dict:
    return distill_recipe(
        TEACHER,
        seed=seed,
        distill_env={"envs": 4},
        dagger={
            "bc_steps": 400,
            "dagger_iterations": iterations,
            "steps_per_iteration": 200,
            "bc_epochs": 1,
            "epochs_base": 1,
            "epochs_per_iteration": 0,
        },
    )


def untimed(figures) -> dict:
    return {k: v for k, v in figures if k not in TIMED and not k.startswith("time/")}


def test_distillation_recipes_are_checked_by_the_rust_structs(tmp_path):
    recipe = small_distill()
    assert recipe["teacher"] == str(TEACHER) and recipe["distill_env"]["envs"] == 4
    assert recipe["dagger"]["seed"] == 3 and recipe["student"]["seed"] == 3
    with pytest.raises(locotouch.ConfigError, match="dagger"):
        distill_recipe(TEACHER, dagger={"bc_step": 400})
    with pytest.raises(OSError):
        distill_recipe(tmp_path / "no-teacher")


def test_one_dagger_worker_is_examples_distill_bit_for_bit(ray_cluster, tmp_path):
    rust = tmp_path / "rust"
    subprocess.run(
        [str(rust_example("distill")), "--teacher", str(TEACHER), "--out", str(rust),
         "--envs", "4", "--bc-steps", "400", "--dagger-iterations", "1",
         "--steps-per-iteration", "200", "--bc-epochs", "1", "--epochs-base", "1",
         "--seed", "3", "--threads", "1"],
        check=True,
        capture_output=True,
    )
    recipe = json.loads((rust / "config.json").read_text())
    assert recipe == small_distill()
    run = DistributedDagger(recipe, tmp_path / "ray", num_workers=1)
    logs = run.train()
    run.close()
    assert run.done and [l["iteration"] for l in logs] == [0, 1]
    reference = native.NativeDaggerLearner(json.dumps(recipe))
    assert_same_run(
        logs, run.learner.weights(), reference, rust, "dagger_last.safetensors", untimed
    )
    # The run directory is a model directory: the student acts from it.
    policy = locotouch.load_policy(tmp_path / "ray")
    assert policy.kind == "student"


def test_a_killed_dagger_worker_is_replaced_and_its_episodes_in_flight_are_dropped_once(
    ray_cluster, tmp_path
):
    run = DistributedDagger(small_distill(iterations=2), tmp_path / "run", num_workers=2)
    before = run.worker_pids()

    def kill_worker_0(iteration, workers):
        if iteration == 1:
            time.sleep(0.5)  # its collection under way
            os.kill(before[0], signal.SIGKILL)

    logs = run.train(on_collect=kill_worker_0)
    after = run.worker_pids()
    run.close()
    assert after[0] != before[0] and after[1] == before[1]
    assert [l["iteration"] for l in logs] == [0, 1, 2]
    figures = [dict(l["figures"]) for l in logs]
    # Each worker's share met in every iteration; every completed episode in the buffer once.
    assert all(f["collected_steps"] >= 2 * math.ceil(400 / 2) for f in figures[:1])
    assert all(f["collected_steps"] >= 2 * 100 for f in figures[1:])
    assert run.learner.buffer_steps == sum(int(f["collected_steps"]) for f in figures)
    assert figures[-1]["buffer_steps"] == run.learner.buffer_steps
    # Steps counted as the workers that returned took them (the killed call's are not).
    steps = [logs[0]["total_steps"]] + [
        b["total_steps"] - a["total_steps"] for a, b in zip(logs, logs[1:])
    ]
    assert all(s % 4 == 0 and s > 0 for s in steps)
    assert run.total_steps == logs[-1]["total_steps"]


def test_a_dagger_run_resumes_from_its_checkpoint(ray_cluster, tmp_path):
    out = tmp_path / "run"
    run = DistributedDagger(small_distill(iterations=2), out, num_workers=2)
    run.train(iterations=2)
    weights, steps = run.learner.weights(), run.total_steps
    run.close()
    with pytest.raises(FileExistsError):
        DistributedDagger(small_distill(iterations=2), out, num_workers=2)
    resumed = DistributedDagger.resume(out, num_workers=2)
    assert (resumed.iteration, resumed.total_steps) == (2, steps)
    assert np.array_equal(resumed.learner.weights(), weights)
    logs = resumed.train()
    resumed.close()
    assert [l["iteration"] for l in logs] == [2] and resumed.done
    # The buffer refilled from the resumed student's rollouts alone.
    assert resumed.learner.buffer_steps == dict(logs[0]["figures"])["collected_steps"]
    assert len(native.read_training_logs(str(out / "training.csv"))) == 3
    assert (out / "student.safetensors").is_file() and (out / "training.png").is_file()
