"""`Sb3VecEnv`: a `locotouch.VectorEnv` behind Stable-Baselines3's `VecEnv` interface.

::

    from stable_baselines3 import PPO
    import locotouch
    from locotouch.sb3 import Sb3VecEnv

    env = Sb3VecEnv(locotouch.VectorEnv(64, preset="teacher"), observation="actor")
    PPO("MlpPolicy", env, n_steps=24, batch_size=1536).learn(1_000_000)

`observation` picks the group the policy reads (`actor`, `critic`, `proprio`, `privileged`,
`tactile`), or `None` for the whole dict (SB3's `MultiInputPolicy`). Importing this module
needs stable-baselines3 (and so PyTorch).
"""

from __future__ import annotations

from typing import Any, Iterable, Sequence

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from .vector import VectorEnv


class Sb3VecEnv(VecEnv):
    """SB3's `VecEnv` over a `locotouch.VectorEnv`: `dones = terminated | truncated`, each
    ended environment's info has `terminal_observation` (its episode's last observation)
    and `TimeLimit.truncated`; `episode` (`r`, `l`) is reported as SB3's `Monitor` would,
    with `termination` the failure's cause. Observations are copies."""

    def __init__(self, env: VectorEnv, observation: str | None = "actor") -> None:
        if not isinstance(env.unwrapped, VectorEnv):
            raise TypeError(f"expected a locotouch.VectorEnv, got {type(env).__name__}")
        self.env = env
        self.key = observation
        space = env.unwrapped.single_observation_space
        if observation is not None:
            if observation not in space.spaces:
                raise ValueError(f"observation {observation!r}: the groups are {sorted(space.spaces)}")
            space = space.spaces[observation]
        self.render_mode = None
        super().__init__(env.num_envs, space, env.unwrapped.single_action_space)
        self._actions: np.ndarray | None = None
        self._returns = np.zeros(self.num_envs, dtype=np.float64)
        self._lengths = np.zeros(self.num_envs, dtype=np.int64)

    def _pick(self, obs: dict[str, np.ndarray]) -> Any:
        if self.key is None:
            return {k: v.copy() for k, v in obs.items()}
        return obs[self.key].copy()

    def reset(self) -> Any:
        """Resets every world (the seed of `seed()`, if set, rebuilds them from it)."""
        seed = self._seeds[0]
        obs, _ = self.env.reset(seed=seed)
        self._seeds = [None] * self.num_envs
        self._returns[:] = 0.0
        self._lengths[:] = 0
        return self._pick(obs)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> tuple[Any, np.ndarray, np.ndarray, list[dict]]:
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async()")
        obs, rew, terminated, truncated, info = self.env.step(self._actions)
        self._actions = None
        dones = terminated | truncated
        self._returns += rew
        self._lengths += 1
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if dones.any():
            final = self.env.unwrapped.final_observations()
            causes = info["termination"]
            for i in np.flatnonzero(dones):
                last = {k: v[i].copy() for k, v in final.items()}
                cause = next((c for c, f in causes.items() if f[i]), None)
                infos[i] = {
                    "terminal_observation": last if self.key is None else last[self.key],
                    "TimeLimit.truncated": bool(truncated[i] and not terminated[i]),
                    "episode": {"r": float(self._returns[i]), "l": int(self._lengths[i])},
                    "termination": cause,
                }
                self._returns[i] = 0.0
                self._lengths[i] = 0
        return self._pick(obs), rew.copy(), dones.copy(), infos

    def close(self) -> None:
        self.env.close()

    def seed(self, seed: int | None = None) -> Sequence[None | int]:
        """The next `reset()` rebuilds every world from `seed` (environment `i` from `seed`
        and `i`)."""
        self._seeds = [seed] * self.num_envs
        return [seed] * self.num_envs

    def _indices(self, indices: Any) -> Iterable[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int):
            return [indices]
        return indices

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        value = getattr(self.env.unwrapped, attr_name)
        return [value for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        setattr(self.env.unwrapped, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any) -> list[Any]:
        result = getattr(self.env.unwrapped, method_name)(*method_args, **method_kwargs)
        return [result for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: Any = None) -> list[bool]:
        return [False for _ in self._indices(indices)]
