"""`TransportEnv`: one robot as a `gymnasium.Env`, for the libraries that take one."""

from __future__ import annotations

import json
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from . import _locotouch as _native
from ._config import ConfigLike, _to_json
from .vector import NUM_JOINTS, check_actions, observation_views, single_observation_space


class TransportEnv(gymnasium.Env):
    """One Go1 transport environment (the Rust `TransportEnv` of a one-world batch).

    The same configuration, observations (a dict of groups), actions and episode ends as
    `locotouch.VectorEnv`; observations and infos are copies (safe to keep). The episode ends
    with `terminated` (a failure, its cause in `info["termination"]`) or `truncated` (the
    time limit); call `reset()` then, as Gymnasium requires. `reset(seed=s)` rebuilds the
    world from `s`: the same seed and actions give the same episode.

    Registered as `locotouch/Transport-v0` (the teacher's task), `locotouch/TransportTactile-v0`
    (the student's: the skin on) and `locotouch/Locomotion-v0`:
    `gymnasium.make("locotouch/Transport-v0", config={...})`.
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        preset: str = "teacher",
        config: ConfigLike = None,
        seed: int = 0,
        num_threads: int | None = 1,
        render_mode: str | None = None,
    ) -> None:
        if render_mode is not None:
            raise ValueError(f"render_mode {render_mode!r}: this environment does not render")
        resolved = _native.resolve_config_json(preset, _to_json("config", config))
        self._native = _native.NativeBatchEnv(resolved, 1, int(seed), num_threads, True)
        self.config: dict[str, Any] = json.loads(resolved)
        self.preset = preset
        clip = np.float32(self._native.action_clip)
        self.action_space = spaces.Box(-clip, clip, shape=(NUM_JOINTS,), dtype=np.float32)
        self.observation_space = single_observation_space(self._native)
        self._obs = observation_views(self._native)
        self._final = observation_views(self._native, final=True)
        self.reward_term_names: list[str] = list(self._native.reward_term_names)
        self.termination_names: list[str] = list(_native.NativeBatchEnv.termination_names())

    @property
    def max_episode_steps(self) -> int:
        """Policy steps of a full episode."""
        return int(self._native.max_episode_steps)

    @property
    def native(self) -> Any:
        """The Rust environment (a one-world `NativeBatchEnv`)."""
        return self._native

    def _row(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {k: v[0].copy() for k, v in obs.items()}

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Starts an episode; `seed` rebuilds the world from it first."""
        super().reset(seed=seed)
        if options:
            raise ValueError(f"reset options: {sorted(options)}; this environment takes none")
        if seed is not None:
            self._native.reseed(int(seed))
            self.action_space.seed(int(seed))
        else:
            self._native.reset(False)
        return self._row(self._obs), {}

    def step(
        self, action: Any
    ) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        """One policy step (0.02 s); see the class's docs."""
        a = np.asarray(action)
        if a.shape != (NUM_JOINTS,):
            raise ValueError(f"action: shape {a.shape}; expected ({NUM_JOINTS},)")
        native = self._native
        native.step(check_actions(a[None, :], 1))
        terminated = bool(native.terminated[0])
        truncated = bool(native.truncated[0])
        terms = native.terms[0]
        info: dict[str, Any] = {
            "reward_terms": {n: float(terms[k]) for k, n in enumerate(self.reward_term_names)}
        }
        if terminated or truncated:
            # The world was reset inside the step; the episode's last observation is kept.
            obs = self._row(self._final)
            code = int(native.termination[0])
            info["termination"] = self.termination_names[code] if code >= 0 else None
            info["episode_steps"] = int(native.episode_steps[0])
        else:
            obs = self._row(self._obs)
        return obs, float(native.reward[0]), terminated, truncated, info

    def close(self) -> None:
        """Frees the world; later calls raise `locotouch.ClosedError`."""
        self._native.close()
