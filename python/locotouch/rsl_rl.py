"""`RslRlVecEnv`: a `locotouch.VectorEnv` behind rsl_rl's `VecEnv` interface.

rsl_rl (`pip install rsl-rl-lib`, the authors' learner; PyTorch and tensordict) trains on
this wrapper as on an IsaacLab task::

    from rsl_rl.runners import OnPolicyRunner
    import locotouch
    from locotouch.rsl_rl import RslRlVecEnv

    env = RslRlVecEnv(locotouch.VectorEnv(256, preset="teacher", seed=0))
    runner = OnPolicyRunner(env, train_cfg, log_dir="runs/teacher", device="cpu")
    runner.learn(num_learning_iterations=500, init_at_random_ep_len=True)

The observation groups are `actor`, `critic`, `proprio`, and `privileged` and `tactile`
where the configuration has them (`tactile` flattened to 442 values); map them with the
runner configuration's `obs_groups`, for example `{"actor": ["actor"], "critic": ["critic"]}`
for the teacher. Importing this module needs torch, tensordict and rsl_rl.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from .vector import VectorEnv


class RslRlVecEnv(VecEnv):
    """rsl_rl's `VecEnv` over a `locotouch.VectorEnv` (its tensors on `device`).

    - `step` returns `(obs, rewards, dones, extras)` with `dones = terminated | truncated`,
      `extras["time_outs"]` the truncations (rsl_rl bootstraps their values) and
      `extras["final_obs"]` the ended episodes' last observations (for SAC);
      `extras["log"]` has the mean of each reward term (`/reward/<term>`) and the share of
      each failure cause among the ended episodes (`/termination/<cause>`).
    - The returned tensors are copies: rsl_rl keeps the last observation until it stores the
      transition, and the environment rewrites its arrays in place at every step.
    - `episode_length_buf` reads and sets the environments' episode steps, so the runner's
      `init_at_random_ep_len` staggers the time limits.
    """

    def __init__(self, env: VectorEnv, device: str | torch.device = "cpu") -> None:
        if not isinstance(env.unwrapped, VectorEnv):
            raise TypeError(f"expected a locotouch.VectorEnv, got {type(env).__name__}")
        self.env = env
        self._native = env.unwrapped.native
        self.num_envs = env.num_envs
        self.num_actions = 12
        self.max_episode_length = env.unwrapped.max_episode_steps
        self.device = torch.device(device)
        self.cfg: dict[str, Any] = env.unwrapped.config
        self._obs: dict[str, np.ndarray] | None = None

    @property
    def episode_length_buf(self) -> torch.Tensor:
        """Each environment's current episode length (policy steps)."""
        return torch.from_numpy(self._native.episode_lengths().astype(np.int64)).to(self.device)

    @episode_length_buf.setter
    def episode_length_buf(self, steps: torch.Tensor) -> None:
        s = steps.detach().to("cpu").numpy().astype(np.uint32).reshape(self.num_envs)
        self._native.set_episode_lengths(np.ascontiguousarray(s))

    def _tensordict(self, obs: dict[str, np.ndarray]) -> TensorDict:
        n = self.num_envs
        groups = {
            k: torch.from_numpy(np.array(v, dtype=np.float32).reshape(n, -1)).to(self.device)
            for k, v in obs.items()
        }
        return TensorDict(groups, batch_size=[n], device=self.device)

    def get_observations(self) -> TensorDict:
        """The current observations (after construction, a reset or the last step)."""
        if self._obs is None:
            self._obs, _ = self.env.reset()
        return self._tensordict(self._obs)

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        """One policy step of every environment."""
        a = actions.detach().to("cpu", torch.float32).numpy()
        obs, rew, terminated, truncated, info = self.env.step(a)
        self._obs = obs
        dones = terminated | truncated
        log: dict[str, float] = {
            f"/reward/{k}": float(v.mean()) for k, v in info["reward_terms"].items()
        }
        ended = int(dones.sum())
        if ended:
            for cause, flags in info["termination"].items():
                log[f"/termination/{cause}"] = float(flags.sum()) / ended
        extras: dict[str, Any] = {
            "time_outs": torch.from_numpy(truncated.copy()).to(self.device),
            "final_obs": self._tensordict(self.env.unwrapped.final_observations()),
            "log": log,
        }
        return (
            self._tensordict(obs),
            torch.from_numpy(rew.copy()).to(self.device),
            torch.from_numpy(dones.astype(np.int64)).to(self.device),
            extras,
        )

    def close(self) -> None:
        """Closes the environment."""
        self.env.close()
