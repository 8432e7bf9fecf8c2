"""Trained policies: the shipped teacher and student, or a model directory of your own."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from . import _locotouch as _native


class Policy:
    """A trained policy (`load_policy`, `shipped_policy`): a PPO teacher's mean action or a
    tactile student's (its Conv-GRU memory carried between calls)."""

    def __init__(self, native: Any) -> None:
        self._native = native

    @property
    def kind(self) -> str:
        """`teacher` or `student`."""
        return self._native.kind

    @property
    def dir(self) -> Path:
        """The model directory."""
        return Path(self._native.dir)

    @property
    def env_config(self) -> dict[str, Any]:
        """The environment the policy was trained on: `VectorEnv(n, config=p.env_config)`
        runs it on its own task (the curriculum starts at its beginning; `evaluate` uses
        the final ranges)."""
        return json.loads(self._native.env_config_json)

    @property
    def recipe(self) -> dict[str, Any]:
        """The model directory's `config.json`."""
        return json.loads(self._native.recipe_json)

    def act(
        self,
        actor: Any,
        tactile: Any = None,
        episode_start: Any = None,
    ) -> np.ndarray:
        """Deterministic actions `(n, 12)` for `actor` `(n, actor_dim)` (a student reads its
        first `proprio_dim` columns) and, for a student, `tactile` `(n, 2, 17, 13)` or
        `(n, 442)`, with `episode_start` `(n,)` true where a world's observation is the first
        of its episode (pass the last step's `terminated | truncated`). `obs` of a
        `VectorEnv` can be passed as `policy.act(**policy.inputs(obs))`."""
        actor = np.ascontiguousarray(actor, dtype=np.float32)
        if actor.ndim != 2:
            raise ValueError(f"actor: shape {actor.shape}; expected (n, actor_dim)")
        n = actor.shape[0]
        t = None
        if tactile is not None:
            t = np.ascontiguousarray(tactile, dtype=np.float32).reshape((n, -1))
        s = None
        if episode_start is not None:
            s = np.ascontiguousarray(episode_start, dtype=np.bool_).reshape(n)
        return self._native.act(actor, t, s)

    def inputs(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The arguments of `act` from a `VectorEnv`'s observation dict."""
        out = {"actor": obs["actor"]}
        if self.kind == "student":
            if "tactile" not in obs:
                raise ValueError("a student reads the tactile group: use a config with observations.tactile")
            out["tactile"] = obs["tactile"]
        return out

    def evaluate(
        self,
        trajectories: int = 8000,
        worlds: int = 1000,
        seed: int = 12345,
        horizons_s: tuple[float, float] = (5.0, 10.0),
    ) -> dict[str, Any]:
        """The paper's success protocol on the policy's own environment, in Rust: B (zero
        commands) and T (commands from the final ranges), `trajectories` of each, a success
        where a trajectory has not failed by a horizon. Returns the table: `row` (B-5s,
        B-10s, T-5s, T-10s in %), `balance` and `transport` (successes, failures by cause,
        tracking errors) and `config`."""
        eval_json = json.dumps(
            {
                "trajectories": int(trajectories),
                "worlds": int(worlds),
                "seed": int(seed),
                "horizons_s": [float(h) for h in horizons_s],
            }
        )
        table = json.loads(self._native.evaluate(eval_json))
        table["row"] = [
            table["balance"]["success_pct"][0],
            table["balance"]["success_pct"][1],
            table["transport"]["success_pct"][0],
            table["transport"]["success_pct"][1],
        ]
        return table

    def __repr__(self) -> str:
        return f"locotouch.Policy(kind={self.kind!r}, dir={str(self.dir)!r})"


def load_policy(
    dir: str | os.PathLike[str], checkpoint: str | os.PathLike[str] | None = None, num_threads: int = 1
) -> Policy:
    """Loads the model directory `dir` (`config.json` and a checkpoint: `ppo_last.safetensors`
    for a teacher, `student.safetensors` for a student, or `checkpoint`)."""
    return Policy(_native.NativePolicy(os.fspath(dir), None if checkpoint is None else os.fspath(checkpoint), num_threads))


def shipped_policy(name: str = "teacher", dir: str | os.PathLike[str] | None = None, num_threads: int = 1) -> Policy:
    """A policy shipped inside the package (`teacher`: B-5s 100.00, B-10s 100.00, T-5s 100.00,
    T-10s 100.00 % over 8,000 trajectories a task; `student`: 100.00, 99.99, 100.00, 99.97 %),
    unpacked into `dir` (default: a directory under the system's temporary directory)."""
    base = Path(dir) if dir is not None else Path(tempfile.gettempdir()) / f"locotouch-models-{_native.__version__}"
    return load_policy(_native.unpack_shipped(name, os.fspath(base)), num_threads=num_threads)


def evaluate(policy: Policy, **protocol: Any) -> dict[str, Any]:
    """`policy.evaluate(**protocol)`: the paper's success table in one call."""
    return policy.evaluate(**protocol)



def save_actor_critic(
    out_dir: str | os.PathLike[str],
    recipe: dict[str, Any],
    tensors: dict[str, np.ndarray],
    trained_with: str,
) -> Path:
    """Writes networks trained by another learner as one of our model directories
    (`config.json` = `recipe`, `ppo_last.safetensors`), which `load_policy` reads: `tensors`
    are the actor's and the critic's linear layers in order, `actor.<2i>.weight` `[out, in]`
    and `actor.<2i>.bias` (`critic.*` alike), and `log_std` `[actions]`; their shapes must be
    `recipe["policy"]`'s (checked when the directory is loaded). Needs `safetensors`."""
    from safetensors.numpy import save_file  # pip install safetensors

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    meta = {
        "format": "locotouch-policy",
        "kind": "actor_critic",
        "config": json.dumps(recipe["policy"]),
        "trained_with": trained_with,
    }
    arrays = {k: np.ascontiguousarray(v, dtype=np.float32) for k, v in tensors.items()}
    save_file(arrays, str(out / "ppo_last.safetensors"), metadata=meta)
    (out / "config.json").write_text(json.dumps(recipe, indent=2))
    return out
