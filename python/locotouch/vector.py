"""`VectorEnv`: the batched transport environment as a Gymnasium 1.x vector environment."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from gymnasium.vector import VectorEnv as _GymVectorEnv
from gymnasium.vector.utils import batch_space

from . import _locotouch as _native
from ._config import ConfigLike, _to_json

NUM_JOINTS = 12
"""Actions per robot: joint position offsets in leg order FR, FL, RR, RL (hip, thigh, calf)."""


def check_actions(actions: Any, num_envs: int) -> np.ndarray:
    """`actions` as the C-contiguous float32 `(num_envs, 12)` array the environment reads.

    Any real floating dtype is accepted (float64 is rounded to float32); integers, booleans and
    other dtypes raise `TypeError`, a wrong shape `ValueError`. Non-finite values are refused
    by the environment itself, before anything moves.
    """
    a = np.asarray(actions)
    if a.dtype.kind != "f":
        raise TypeError(
            f"actions: dtype {a.dtype}; expected a floating dtype (float32), shape ({num_envs}, {NUM_JOINTS})"
        )
    if a.shape != (num_envs, NUM_JOINTS):
        raise ValueError(f"actions: shape {a.shape}; expected ({num_envs}, {NUM_JOINTS})")
    # A float64 beyond float32's range becomes inf here, which the environment then refuses
    # with the element named (no NumPy warning on the way).
    with np.errstate(over="ignore"):
        return np.ascontiguousarray(a, dtype=np.float32)


def observation_views(native: Any, final: bool = False) -> dict[str, np.ndarray]:
    """The observation groups as views of the native environment's arrays (no copies).

    - `actor`: the policy's input (proprioception, then the object state where the actor sees
      it), `(n, actor_dim)`;
    - `critic`: the critic's input (noise-free, with the object state in transport, and the
      privileged block at its end with `observations.critic_privileged`), `(n, critic_dim)`;
    - `proprio`: the first `proprio_dim` columns of `actor` (what a tactile student reads);
    - `privileged`: the last 16 columns of `critic` (only with `critic_privileged`);
    - `tactile`: the delayed binary taxel maps, `(n, 2, 17, 13)` (only with the tactile group).
    """
    actor = native.final_actor if final else native.actor
    critic = native.final_critic if final else native.critic
    tactile = native.final_tactile if final else native.tactile
    _, _, tactile_dim, proprio_dim, privileged_dim = native.dims
    n = native.num_envs
    obs = {"actor": actor, "critic": critic, "proprio": actor[:, :proprio_dim]}
    if privileged_dim:
        obs["privileged"] = critic[:, critic.shape[1] - privileged_dim :]
    if tactile_dim:
        obs["tactile"] = tactile.reshape((n, *native.tactile_shape))
    return obs


def single_observation_space(native: Any) -> spaces.Dict:
    """The observation space of one robot, a `Dict` of the groups `observation_views` gives."""
    actor_dim, critic_dim, tactile_dim, proprio_dim, privileged_dim = native.dims
    inf = np.float32(np.inf)

    def box(*shape: int) -> spaces.Box:
        return spaces.Box(-inf, inf, shape=shape, dtype=np.float32)

    groups: dict[str, spaces.Space] = {
        "actor": box(actor_dim),
        "critic": box(critic_dim),
        "proprio": box(proprio_dim),
    }
    if privileged_dim:
        groups["privileged"] = box(privileged_dim)
    if tactile_dim:
        groups["tactile"] = spaces.Box(0.0, 1.0, shape=native.tactile_shape, dtype=np.float32)
    return spaces.Dict(groups)


class VectorEnv(_GymVectorEnv):
    """`num_envs` Go1 transport environments stepped in parallel in Rust (rayon), as a
    Gymnasium 1.x `VectorEnv`.

    - **Configuration**: `preset` (`teacher`, `student`, `transport`, `teacher_no_object`,
      `locomotion`; see `locotouch.presets()`) with `config` merged over it: a dict (nested
      dicts merged key by key) or a JSON text of `locotouch_env::EnvConfig` fields. An unknown
      field or a wrong type raises `locotouch.ConfigError` naming its path.
    - **Observations**: a dict of groups, see `observation_views` (`actor`, `critic`,
      `proprio`, and `privileged`, `tactile` where the configuration has them).
    - **Actions**: `(num_envs, 12)` joint position offsets (scaled by `action.scale` around the
      default pose), clipped to +-`action.clip`.
    - **Episodes**: `terminated` when the robot or the object fails (the cause is in
      `info["termination"]`), `truncated` at the episode's time limit; autoreset is
      **same-step** (`metadata["autoreset_mode"]`): an environment that ended is reset inside
      `step`, its row of the observation is the new episode's first, and the ended episode's
      last observation is `info["final_obs"][i]` (`info["_final_obs"]` marks the rows).
    - **Copies**: with `copy=False` (the default) the returned arrays are the environment's own
      buffers, overwritten by the next `step` or `reset`: nothing is copied. Copy what you keep
      (`copy=True` returns fresh arrays, as Gymnasium's own vector environments do).
    - **Seeds**: environment `i` draws from a stream of `seed` and `i`; the same seed gives the
      same trajectories for the same actions, whatever `num_threads`. `reset(seed=s)`
      rebuilds every world from `s` (and restarts the command curriculum).
    - **Threads**: `num_threads=None` steps on rayon's global pool (every core); an int gives
      the environment a pool of its own (one Ray worker per core, say).
    - **Info**: `reward_terms` (each weighted term, `(num_envs,)`), `termination` (a bool array
      per cause), `episode_steps` (the ended episodes' lengths), each with its `_key` mask.
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int = 1,
        preset: str = "teacher",
        config: ConfigLike = None,
        seed: int = 0,
        num_threads: int | None = None,
        copy: bool = False,
        random_episode_lengths: bool = False,
    ) -> None:
        if not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs: {num_envs!r}; expected an int >= 1")
        resolved = _native.resolve_config_json(preset, _to_json("config", config))
        self._native = _native.NativeBatchEnv(
            resolved, int(num_envs), int(seed), num_threads, True
        )
        self.num_envs = int(num_envs)
        self.copy = copy
        self.random_episode_lengths = random_episode_lengths
        self.preset = preset
        self.config: dict[str, Any] = json.loads(resolved)
        clip = np.float32(self._native.action_clip)
        self.single_action_space = spaces.Box(-clip, clip, shape=(NUM_JOINTS,), dtype=np.float32)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.single_observation_space = single_observation_space(self._native)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._obs = observation_views(self._native)
        self._final = observation_views(self._native, final=True)
        self.reward_term_names: list[str] = list(self._native.reward_term_names)
        self.termination_names: list[str] = list(_native.NativeBatchEnv.termination_names())
        terms = self._native.terms
        self._terms = {name: terms[:, k] for k, name in enumerate(self.reward_term_names)}
        self._all = np.ones(self.num_envs, dtype=np.bool_)
        self._seed = int(seed)
        self.action_space.seed(int(seed))
        self.observation_space.seed(int(seed))

    # -- facts -------------------------------------------------------------------------

    @property
    def max_episode_steps(self) -> int:
        """Policy steps of a full episode (`episode_length_s / policy_dt_s`)."""
        return int(self._native.max_episode_steps)

    @property
    def policy_dt_s(self) -> float:
        """The policy step, s (0.02: 50 Hz)."""
        return float(self._native.policy_dt_s)

    @property
    def native(self) -> Any:
        """The Rust environment (`locotouch._locotouch.NativeBatchEnv`)."""
        return self._native

    @property
    def closed(self) -> bool:
        """`close()` was called."""
        return bool(self._native.closed)

    @closed.setter
    def closed(self, value: bool) -> None:  # Gymnasium's base class sets it
        pass

    def commands(self) -> np.ndarray:
        """Each environment's velocity command `(num_envs, 3)`: vx, vy (m/s), wz (rad/s)."""
        return self._native.commands()

    def set_commands(self, commands: Any) -> None:
        """Sets every environment's command (a scripted run) until its next resample."""
        self._native.set_commands(np.ascontiguousarray(commands, dtype=np.float32))

    # -- the API -----------------------------------------------------------------------

    def _out(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {k: v.copy() for k, v in obs.items()} if self.copy else obs

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Resets every world. `seed`: rebuild them from this seed (an int; environment `i`
        draws from `seed` and `i`). `options={"random_episode_lengths": True}`: episodes start
        at random steps of their length (rsl_rl's `init_at_random_ep_len`)."""
        options = options or {}
        unknown = set(options) - {"random_episode_lengths"}
        if unknown:
            raise ValueError(f"reset options: unknown {sorted(unknown)}; known: random_episode_lengths")
        if seed is not None:
            if not isinstance(seed, (int, np.integer)):
                raise TypeError(
                    f"seed: {seed!r}; expected one int (environment i is seeded from it and i)"
                )
            self._native.reseed(int(seed))
            self._seed = int(seed)
            self.action_space.seed(int(seed))
        random_lengths = bool(options.get("random_episode_lengths", self.random_episode_lengths))
        if seed is None or random_lengths:
            self._native.reset(random_lengths)
        return self._out(self._obs), {}

    def step(
        self, actions: Any
    ) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One policy step of every environment (see the class's docs for the outputs)."""
        a = check_actions(actions, self.num_envs)
        native = self._native
        native.step(a)
        terminated, truncated = native.terminated, native.truncated
        ended = terminated | truncated
        code = native.termination
        infos: dict[str, Any] = {
            "reward_terms": self._terms,
            "_reward_terms": self._all,
            "termination": {name: code == k for k, name in enumerate(self.termination_names)},
            "_termination": terminated.copy(),
            "episode_steps": native.episode_steps.copy(),
            "_episode_steps": ended,
        }
        if ended.any():
            final = np.full(self.num_envs, None, dtype=object)
            for i in np.flatnonzero(ended):
                final[i] = {k: v[i].copy() for k, v in self._final.items()}
            infos["final_obs"] = final
            infos["_final_obs"] = ended.copy()
        if self.copy:
            infos["reward_terms"] = {k: v.copy() for k, v in self._terms.items()}
            return (
                self._out(self._obs),
                native.reward.copy(),
                terminated.copy(),
                truncated.copy(),
                infos,
            )
        return self._obs, native.reward, terminated, truncated, infos

    def final_observations(self) -> dict[str, np.ndarray]:
        """The last observations of the episodes that ended in the last step, batched (views;
        valid in the rows where `terminated | truncated`): what an off-policy learner stores
        as the next observation of those transitions."""
        return self._final

    def close_extras(self, **kwargs: Any) -> None:
        """Frees the worlds; later calls raise `locotouch.ClosedError`."""
        self._native.close()

    def __repr__(self) -> str:
        return f"locotouch.VectorEnv(num_envs={self.num_envs}, preset={self.preset!r}, seed={self._seed})"
