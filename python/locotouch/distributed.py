"""Our PPO trainer and the student's DAgger across machines, on Ray.

The environment workers are Ray actors, each stepping a batch of worlds (`BatchEnv`, in Rust)
with the actions of the weights the learner last sent; the learner, in the driver, is the
Rust PPO update (`Ppo::learn` on the workers' rollouts, concatenated over their worlds).
Ray does the rest: placement (each worker reserves `threads_per_worker` CPUs wherever the
cluster has them), transport (the weights are put in the object store once an iteration, the
rollouts come back through it as NumPy arrays), restarts (an actor whose process dies is
started again, and its pending collection re-run, `max_restarts` / `max_task_retries`).

The halves are the in-process trainer's own code (`RolloutCollector`, `Rollout::concat_envs`,
`Ppo::learn`, the runner's seeds, its checkpoint format and its `training.csv`), so:

- one worker is `examples/train.rs` on the same recipe, bit for bit;
- `n` workers of `m` worlds train as one batch of `n * m` worlds (worker `k`'s worlds and
  action noise seeded `worker_seed(seed, k)`), each worker's command curriculum advancing
  on its own episodes;
- the run directory is `examples/train.rs`'s (`config.json`, `ppo_<iteration>.safetensors`,
  `ppo_last.safetensors`, `training.csv`, `training.png`): `load_policy(dir)`, the Rust
  evaluation and `examples/train.rs --resume` read it, and `DistributedPpo.resume` continues
  either's run.

```python
import ray
from locotouch.distributed import DistributedPpo, ppo_recipe

ray.init(address="auto")  # or a local cluster: ray.init()
recipe = ppo_recipe("teacher", train_env={"envs": 256, "seed": 0}, policy={"seed": 0})
run = DistributedPpo(recipe, "runs/teacher-ray", num_workers=4, envs_per_worker=256)
logs = run.train(iterations=1500, budget_s=3600)
```

`DistributedDagger` does the same for the tactile student's BC + DAgger (`examples/distill.rs`):
the workers step the distillation environment with the teacher (behaviour cloning) or the
student the learner sent, label every step with the teacher's action and send back their
completed episodes (packed: a few arrays, the binary tactile maps as bits); the learner keeps
the aggregated buffer and trains the student on it. One worker is `examples/distill.rs` on
the same recipe, bit for bit; the run directory is its (`config.json`,
`dagger_last.safetensors`, `student.safetensors`, `training.csv`).

```python
from locotouch.distributed import DistributedDagger, distill_recipe

recipe = distill_recipe("models/teacher_warm", seed=0, distill_env={"envs": 128})
run = DistributedDagger(recipe, "runs/student-ray", num_workers=4)
logs = run.train(budget_s=3600)
```
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from . import _locotouch as _native

__all__ = ["DistributedDagger", "DistributedPpo", "distill_recipe", "ppo_recipe"]


def ppo_recipe(task: str = "teacher", **overrides: Any) -> dict[str, Any]:
    """The training recipe `examples/train.rs` starts from for `task` (`teacher`,
    `teacher_no_object`, `locomotion`; the CPU networks 256-128-64, 256 worlds, 24 steps a
    world), with `overrides` (the recipe's fields: `env`, `train_env`, `policy`, `ppo`) merged
    over it, checked by the Rust structs (an unknown field raises `ConfigError` with its path)
    and the networks' widths filled in."""
    text = _native.train_recipe_json(task, json.dumps(overrides) if overrides else None)
    return json.loads(text)


def distill_recipe(
    teacher: str | os.PathLike[str] = "models/teacher_warm", seed: int = 0, **overrides: Any
) -> dict[str, Any]:
    """The distillation recipe `examples/distill.rs` starts from for the teacher in the model
    directory `teacher` (256 worlds, BC on 200,000 teacher steps then 6 DAgger iterations of
    100,000 student steps, the paper's student; everything seeded `seed`), with `overrides`
    (the recipe's fields: `env`, `distill_env`, `student`, `dagger`) merged over it and
    checked by the Rust structs (an unknown field raises `ConfigError` with its path)."""
    text = _native.distill_recipe_json(
        os.fspath(teacher), seed, json.dumps(overrides) if overrides else None
    )
    return json.loads(text)


class _Worker:
    """What every Ray worker body answers: its process and its node."""

    def pid(self) -> int:
        """The worker's process id."""
        return os.getpid()

    def node(self) -> str:
        """The id of the Ray node the worker runs on."""
        import ray

        return ray.get_runtime_context().get_node_id()


class PpoWorker(_Worker):
    """The body of a Ray environment worker (`DistributedPpo` makes it a Ray actor): a batch of
    the recipe's worlds that collects one iteration with the weights it is sent."""

    def __init__(
        self, recipe_json: str, worker: int, envs: int, num_threads: int | None
    ) -> None:
        self._worker = _native.NativePpoWorker(recipe_json, worker, envs, num_threads)
        self._index = worker
        self._fresh = True

    def collect(
        self, weights: np.ndarray, seed: int, env_state: str | None
    ) -> dict[str, Any]:
        """One iteration's rollout (`NativePpoWorker.collect`). A fresh worker (the first
        call, or a replacement Ray started after a crash) first takes the curriculum the
        driver last saw of this worker, `env_state`."""
        if self._fresh and env_state is not None:
            self._worker.restore_env_state(env_state)
        self._fresh = False
        out = self._worker.collect(weights, seed)
        out["worker"] = self._index
        out["pid"] = os.getpid()
        return out


class DaggerWorker(_Worker):
    """The body of a Ray distillation worker (`DistributedDagger` makes it a Ray actor): a batch
    of the recipe's distillation worlds, the teacher, and the student it is sent."""

    def __init__(
        self,
        recipe_json: str,
        teacher_config: str,
        teacher_weights: np.ndarray,
        worker: int,
        envs: int,
        num_threads: int | None,
    ) -> None:
        self._worker = _native.NativeDaggerWorker(
            recipe_json, teacher_config, teacher_weights, worker, envs, num_threads
        )
        self._index = worker
        self._fresh = True

    def collect(
        self, weights: np.ndarray, steps: int, student_acts: bool, fresh_seed: int | None
    ) -> dict[str, Any]:
        """One iteration's episodes (`NativeDaggerWorker.collect`). A fresh worker (a
        replacement Ray started after a crash, or any worker of a resumed run) first reseeds
        its worlds with `fresh_seed`, so that it does not replay its first run's episodes."""
        if self._fresh and fresh_seed is not None:
            self._worker.reseed(fresh_seed)
        self._fresh = False
        out = self._worker.collect(weights, steps, student_acts)
        out["worker"] = self._index
        out["pid"] = os.getpid()
        return out


def _aggregate(parts: Sequence[dict[str, Any]]) -> list[tuple[str, float]]:
    """The workers' environment figures as one batch's: means over the workers (counts summed),
    in the first worker's order."""
    names: list[str] = [name for name, _ in parts[0]["figures"]]
    values: dict[str, list[float]] = {n: [] for n in names}
    for p in parts:
        for name, v in p["figures"]:
            values.setdefault(name, []).append(v)
    out = []
    for name in names:
        vs = [v for v in values[name] if not math.isnan(v)]
        if name.endswith("/count"):
            out.append((name, float(sum(vs))))
        else:
            out.append((name, float(np.mean(vs)) if vs else math.nan))
    return out


def _check_ray(num_workers: int, envs_per_worker: int | None, *threads: int) -> None:
    import ray

    if not ray.is_initialized():
        raise RuntimeError(
            "Ray is not initialised: call ray.init(address=...) first (see docs/python.md)"
        )
    if num_workers < 1:
        raise ValueError(f"num_workers must be at least 1, got {num_workers}")
    if envs_per_worker is not None and envs_per_worker < 1:
        raise ValueError(f"envs_per_worker must be at least 1, got {envs_per_worker}")
    if any(t < 1 for t in threads):
        raise ValueError("threads_per_worker and learner_threads must be at least 1")


def _actor(body: type, threads_per_worker: int, actor_options: dict[str, Any] | None) -> Any:
    """`body` as a Ray actor class reserving `threads_per_worker` CPUs, restarted when its
    process dies, with its pending call run again."""
    import ray

    options: dict[str, Any] = {
        "num_cpus": threads_per_worker,
        "max_restarts": -1,
        "max_task_retries": -1,
    }
    options.update(actor_options or {})
    return ray.remote(body).options(**options)


class _RayRun:
    """What both distributed trainers share: their run directory, their checkpoint's
    counters and log, their Ray workers."""

    workers: list[Any]
    learner: Any
    recipe: dict[str, Any]
    out_dir: Path
    iteration: int
    total_steps: int
    history: list[dict[str, Any]]

    def _start_run_dir(self, last_checkpoint: str) -> None:
        """A new run in `out_dir`: refused where a run's `last_checkpoint` is (resume it),
        else the directory made and the recipe written as `config.json`."""
        checkpoint = self.out_dir / last_checkpoint
        if checkpoint.exists():
            raise FileExistsError(
                f"{checkpoint} exists: {type(self).__name__}.resume(...) continues it, or "
                "choose another out_dir"
            )
        self.out_dir.mkdir(parents=True, exist_ok=True)
        (self.out_dir / "config.json").write_text(json.dumps(self.recipe, indent=2))

    def _restore_checkpoint(self, path: Path, algorithm: str) -> dict[str, str]:
        """The learner from the checkpoint `path` of an `algorithm` run, the iteration and step
        count from its metadata, the log from the run's `training.csv` up to that iteration;
        returns the metadata."""
        meta = self.learner.restore(str(path))
        if meta.get("algorithm") != algorithm:
            name = {"ppo": "PPO", "dagger": "DAgger"}.get(algorithm, algorithm)
            raise ValueError(f"{path}: not a {name} run's checkpoint")
        self.iteration = int(meta["iteration"])
        self.total_steps = int(meta["total_steps"])
        csv = self.out_dir / "training.csv"
        if csv.exists():
            self.history = list(_native.read_training_logs(str(csv)))[: self.iteration]
        return dict(meta)

    def worker_pids(self) -> list[int]:
        """The workers' process ids (a replaced worker has a new one)."""
        import ray

        return ray.get([w.pid.remote() for w in self.workers])

    def close(self) -> None:
        """Stops the workers."""
        import ray

        for w in self.workers:
            ray.kill(w, no_restart=True)
        self.workers = []


class DistributedPpo(_RayRun):
    """PPO with `num_workers` Ray actors collecting and the Rust learner in this process.

    `recipe`: a training recipe (`ppo_recipe`, or a run's `config.json`): its `train_env.seed`
    seeds the run (worlds, action noise, shuffling) as `examples/train.rs`'s `--seed` does.
    `envs_per_worker`: worlds a worker (default: the recipe's `train_env.envs`).
    `threads_per_worker`: CPUs each worker reserves and steps its worlds on.
    `learner_threads`: threads of the update. `save_every`: a checkpoint and the logs every
    this many iterations (and at the end of `train`). `actor_options`: more Ray options for
    the workers (`resources`, `scheduling_strategy`, `runtime_env`). Ray must be initialised
    (`ray.init(...)`) before.
    """

    def __init__(
        self,
        recipe: dict[str, Any] | str,
        out_dir: str | os.PathLike[str],
        *,
        num_workers: int = 2,
        envs_per_worker: int | None = None,
        threads_per_worker: int = 1,
        learner_threads: int = 1,
        save_every: int = 25,
        episode_window: int = 200,
        actor_options: dict[str, Any] | None = None,
        _resume_from: Path | None = None,
    ) -> None:
        _check_ray(num_workers, envs_per_worker, threads_per_worker, learner_threads)
        given = json.loads(recipe) if isinstance(recipe, str) else dict(recipe)
        # Checked and completed by the Rust structs (widths from the environment).
        self.recipe: dict[str, Any] = json.loads(
            _native.train_recipe_json(str(given.get("task", "teacher")), json.dumps(given))
        )
        self._recipe_json = json.dumps(self.recipe)
        self.out_dir = Path(out_dir)
        self.num_workers = num_workers
        self.envs_per_worker = envs_per_worker or int(self.recipe["train_env"]["envs"])
        self.threads_per_worker = threads_per_worker
        self.save_every = save_every
        self.seed = int(self.recipe["train_env"]["seed"])
        self.learner = _native.NativePpoLearner(
            self._recipe_json, episode_window, learner_threads
        )
        self.iteration = 0
        self.total_steps = 0
        self.history: list[dict[str, Any]] = []
        self._env_states: list[str | None] = [None] * num_workers
        if _resume_from is not None:
            self._restore(_resume_from)
        else:
            self._start_run_dir("ppo_last.safetensors")
        actor = _actor(PpoWorker, threads_per_worker, actor_options)
        self.workers = [
            actor.remote(self._recipe_json, k, self.envs_per_worker, threads_per_worker)
            for k in range(num_workers)
        ]

    @classmethod
    def resume(
        cls, out_dir: str | os.PathLike[str], checkpoint: str | None = None, **kwargs: Any
    ) -> DistributedPpo:
        """Continues the run in `out_dir` (a `DistributedPpo`'s or `examples/train.rs`'s):
        its recipe, the learner's networks and Adam state, its iteration and step count, its
        workers' curricula and its log; the workers start fresh episodes. `checkpoint`: a
        file in `out_dir` (default `ppo_last.safetensors`). `kwargs`: as the constructor's."""
        out = Path(out_dir)
        recipe = (out / "config.json").read_text()
        path = out / (checkpoint or "ppo_last.safetensors")
        return cls(recipe, out, _resume_from=path, **kwargs)

    def _restore(self, path: Path) -> None:
        meta = self._restore_checkpoint(path, "ppo")
        states = json.loads(meta["env_states"]) if "env_states" in meta else []
        if not states and "env_state" in meta:
            states = [meta["env_state"]]
        # Workers beyond the checkpoint's take its first worker's curriculum.
        self._env_states = [
            states[k] if k < len(states) else (states[0] if states else None)
            for k in range(self.num_workers)
        ]

    def train(
        self,
        iterations: int,
        budget_s: float | None = None,
        on_collect: Callable[[int, list[Any]], None] | None = None,
    ) -> list[dict[str, Any]]:
        """Runs up to `iterations` iterations, none started after `budget_s` seconds; saves
        every `save_every` and at the end (a budgeted run ends on a checkpoint). Returns this
        call's logs (`iteration`, `total_steps`, `steps_per_s`, `figures`: a list of (name,
        value) as the Rust runner's, plus `time/collect_s` and `time/transport_s`).
        `on_collect(iteration, workers)` is called once an iteration's collections are under
        way (to watch a run, or to kill a worker in a test)."""
        import ray

        start = time.monotonic()
        first = len(self.history)
        for _ in range(iterations):
            if budget_s is not None and time.monotonic() - start >= budget_s:
                break
            t0 = time.monotonic()
            seed = _native.iteration_seed(self.seed, self.iteration)
            weights = ray.put(self.learner.weights())
            pending = [
                w.collect.remote(weights, _native.worker_seed(seed, k), self._env_states[k])
                for k, w in enumerate(self.workers)
            ]
            if on_collect is not None:
                on_collect(self.iteration, self.workers)
            parts: list[dict[str, Any]] = ray.get(pending)
            collect_s = time.monotonic() - t0
            figures = self.learner.learn(parts, seed)
            dt = time.monotonic() - t0
            steps = sum(int(p["steps"]) * int(p["envs"]) for p in parts)
            self.total_steps += steps
            self._env_states = [p["env_state"] for p in parts]
            worker_s = max(float(p["env_s"]) + float(p["inference_s"]) for p in parts)
            env_s = float(np.mean([p["env_s"] for p in parts]))
            inference_s = float(np.mean([p["inference_s"] for p in parts]))
            update_s = dict(figures)["time/update_s"]
            ppo = [f for f in figures if f[0] != "time/update_s"]
            log = {
                "iteration": self.iteration,
                "total_steps": self.total_steps,
                "steps_per_s": steps / max(dt, 1e-9),
                "figures": ppo
                + [
                    ("time/env_s", env_s),
                    ("time/inference_s", inference_s),
                    ("time/update_s", update_s),
                    ("time/collect_s", collect_s),
                    # Dispatch, the object store and the slowest worker's wait for the others.
                    ("time/transport_s", max(collect_s - worker_s, 0.0)),
                ]
                + _aggregate(parts),
            }
            self.history.append(log)
            self.iteration += 1
            if self.save_every > 0 and self.iteration % self.save_every == 0:
                self.save(self.out_dir / f"ppo_{self.iteration}.safetensors")
        self.save(self.out_dir / "ppo_last.safetensors")
        return self.history[first:]

    def save(self, path: str | os.PathLike[str]) -> None:
        """Writes a checkpoint (the runner's metadata, every worker's curriculum) and the
        logs (`training.csv`, `training.png`) into the run directory."""
        meta = {
            "algorithm": "ppo",
            "iteration": str(self.iteration),
            "total_steps": str(self.total_steps),
            "workers": str(self.num_workers),
            "env_states": json.dumps(self._env_states),
        }
        self.learner.save(str(path), meta, self._env_states[0])
        _native.write_training_logs(str(self.out_dir), self.history)


class DistributedDagger(_RayRun):
    """The student's BC + DAgger with `num_workers` Ray actors collecting and the Rust learner
    (the aggregated buffer and the training) in this process.

    `recipe`: a distillation recipe (`distill_recipe`, or a run's `config.json`); its
    `teacher` is a model directory this process reads (the workers are sent the teacher's
    weights through the object store: they need no file). Iteration 0 collects
    `dagger.bc_steps` steps of completed teacher-driven episodes, each later one
    `dagger.steps_per_iteration` of student-driven ones, split evenly over the workers (each
    collects its share, rounded up); episodes still running when a worker's share is met go
    on into the next iteration on that worker, with the newer student. `envs_per_worker`:
    worlds a worker (default: the recipe's `distill_env.envs`). `threads_per_worker`: CPUs
    each worker reserves and steps its worlds on. `learner_threads`: threads of the training.
    `actor_options`: more Ray options for the workers. Ray must be initialised before.
    """

    def __init__(
        self,
        recipe: dict[str, Any] | str,
        out_dir: str | os.PathLike[str],
        *,
        num_workers: int = 2,
        envs_per_worker: int | None = None,
        threads_per_worker: int = 1,
        learner_threads: int = 1,
        actor_options: dict[str, Any] | None = None,
        _resume_from: Path | None = None,
    ) -> None:
        import ray

        _check_ray(num_workers, envs_per_worker, threads_per_worker, learner_threads)
        given = json.loads(recipe) if isinstance(recipe, str) else dict(recipe)
        if "teacher" not in given:
            raise ValueError("a distillation recipe names its teacher (`teacher`): see distill_recipe")
        # Checked by the Rust structs.
        self.recipe: dict[str, Any] = json.loads(
            _native.distill_recipe_json(str(given["teacher"]), 0, json.dumps(given))
        )
        self._recipe_json = json.dumps(self.recipe)
        self.out_dir = Path(out_dir)
        self.num_workers = num_workers
        self.envs_per_worker = envs_per_worker or int(self.recipe["distill_env"]["envs"])
        self.seed = int(self.recipe["dagger"]["seed"])
        self.total_iterations = int(self.recipe["dagger"]["dagger_iterations"]) + 1
        self.learner = _native.NativeDaggerLearner(self._recipe_json, learner_threads)
        self.iteration = 0
        self.total_steps = 0
        self.history: list[dict[str, Any]] = []
        self._resumed = _resume_from is not None
        if _resume_from is not None:
            self._restore_checkpoint(_resume_from, "dagger")
        else:
            self._start_run_dir("dagger_last.safetensors")
        teacher_config, teacher_weights = _native.load_teacher(str(self.recipe["teacher"]))
        # Held for the run: Ray re-runs a replaced worker's constructor with it.
        self._teacher = ray.put(teacher_weights)
        actor = _actor(DaggerWorker, threads_per_worker, actor_options)
        self.workers = [
            actor.remote(
                self._recipe_json,
                teacher_config,
                self._teacher,
                k,
                self.envs_per_worker,
                threads_per_worker,
            )
            for k in range(num_workers)
        ]

    @classmethod
    def resume(cls, out_dir: str | os.PathLike[str], **kwargs: Any) -> DistributedDagger:
        """Continues the run in `out_dir` (a `DistributedDagger`'s or `examples/distill.rs`'s)
        from its `dagger_last.safetensors`: its recipe, the student and its AdamW state, its
        iteration, step count and log. The buffer is not stored: it refills from the resumed
        student's own rollouts, on worlds reseeded for the iteration. `kwargs`: as the
        constructor's."""
        out = Path(out_dir)
        recipe = (out / "config.json").read_text()
        return cls(recipe, out, _resume_from=out / "dagger_last.safetensors", **kwargs)

    @property
    def done(self) -> bool:
        """Whether every iteration of the recipe has run."""
        return self.iteration >= self.total_iterations

    def train(
        self,
        iterations: int | None = None,
        budget_s: float | None = None,
        on_collect: Callable[[int, list[Any]], None] | None = None,
    ) -> list[dict[str, Any]]:
        """Runs up to `iterations` more iterations (default: the recipe's remaining ones),
        none started after `budget_s` seconds; after each, writes the checkpoint
        (`dagger_last.safetensors`), the student's weights (`student.safetensors`) and the
        logs, as `examples/distill.rs` does. Returns this call's logs (`iteration`,
        `total_steps`, `steps_per_s`, `figures`: the Rust runner's, plus `time/transport_s`).
        `on_collect(iteration, workers)` is called once an iteration's collections are under
        way."""
        import ray

        start = time.monotonic()
        first = len(self.history)
        remaining = self.total_iterations - self.iteration
        for _ in range(remaining if iterations is None else min(iterations, remaining)):
            if budget_s is not None and time.monotonic() - start >= budget_s:
                break
            t0 = time.monotonic()
            it = self.iteration
            seed = _native.iteration_seed(self.seed, it)
            share = math.ceil(self.learner.iteration_steps(it) / self.num_workers)
            weights = ray.put(self.learner.weights())
            # A fresh worker past the run's first iteration reseeds its worlds (from the
            # iteration's seed): a replacement must not replay its predecessor's episodes.
            fresh = [
                _native.worker_seed(seed, k) if (it > 0 or self._resumed) else None
                for k in range(self.num_workers)
            ]
            pending = [
                w.collect.remote(weights, share, it > 0, fresh[k])
                for k, w in enumerate(self.workers)
            ]
            if on_collect is not None:
                on_collect(it, self.workers)
            parts: list[dict[str, Any]] = ray.get(pending)
            collect_s = time.monotonic() - t0
            figures = self.learner.learn(parts, it, seed, collect_s)
            dt = time.monotonic() - t0
            steps = sum(int(p["env_steps"]) for p in parts)
            self.total_steps += steps
            worker_s = max(float(p["collect_s"]) for p in parts)
            log = {
                "iteration": it,
                "total_steps": self.total_steps,
                "steps_per_s": steps / max(dt, 1e-9),
                "figures": figures + [("time/transport_s", max(collect_s - worker_s, 0.0))],
            }
            self.history.append(log)
            self.iteration += 1
            self.save()
        return self.history[first:]

    def save(self) -> None:
        """Writes the checkpoint, the student's weights and the logs into the run directory."""
        meta = {
            "algorithm": "dagger",
            "iteration": str(self.iteration),
            "total_steps": str(self.total_steps),
        }
        self.learner.save(
            str(self.out_dir / "dagger_last.safetensors"),
            dict(meta, workers=str(self.num_workers)),
        )
        self.learner.export(str(self.out_dir / "student.safetensors"), meta)
        _native.write_training_logs(str(self.out_dir), self.history)
