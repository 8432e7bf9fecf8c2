"""LocoTouch from Python: the Go1 carrying an unsecured object on its tactile back.

The Rust crates of the LocoTouch project (`locotouch-env`, `-tactile`, `-gait`, `-policy`,
`-discrepancy`, `-models`) behind a Python API:

- `VectorEnv`: the batched transport environment as a Gymnasium 1.x vector environment
  (steps run in Rust without the GIL, into NumPy arrays, no copies); `TransportEnv`: one
  robot as a `gymnasium.Env` (registered as `locotouch/Transport-v0` and friends);
- `locotouch.rsl_rl.RslRlVecEnv`, `locotouch.sb3.Sb3VecEnv`: wrappers for rsl_rl and
  Stable-Baselines3 (imported only when you import them);
- `load_policy`, `shipped_policy`, `Policy.evaluate`: the shipped teacher and student (or
  your own model directories), their actions, and the paper's success protocol;
- `tactile_map`, `f_sym`, `GaitReward`, `read_recording`, `write_recording`, `diagnose`:
  the tactile model, the gait reward, the recording format and the discrepancy workflow.

Units are SI and in the names (`_m`, `_s`, `_rad`, `_n`); leg order FR, FL, RR, RL.
"""

from __future__ import annotations

import gymnasium as _gym

from . import _locotouch
from ._config import default_config, presets, resolve_config
from ._locotouch import ClosedError, ConfigError
from .policy import Policy, evaluate, load_policy, save_actor_critic, shipped_policy
from .single import TransportEnv
from .tools import GaitReward, diagnose, f_sym, read_recording, tactile_map, write_recording
from .vector import VectorEnv

__version__: str = _locotouch.__version__
RAPIER_BUILD: str = _locotouch.RAPIER_BUILD
"""Which rapier3d the extension was built on: `patched` (the repository's fork, fast) or
`released` (crates.io's)."""

__all__ = [
    "ClosedError",
    "ConfigError",
    "GaitReward",
    "Policy",
    "RAPIER_BUILD",
    "TransportEnv",
    "save_actor_critic",
    "VectorEnv",
    "default_config",
    "diagnose",
    "evaluate",
    "f_sym",
    "load_policy",
    "presets",
    "read_recording",
    "resolve_config",
    "shipped_policy",
    "tactile_map",
    "write_recording",
]

_REGISTERED = {
    "locotouch/Transport-v0": "teacher",
    "locotouch/TransportTactile-v0": "student",
    "locotouch/Locomotion-v0": "locomotion",
}
for _id, _preset in _REGISTERED.items():
    if _id not in _gym.registry:
        _gym.register(
            id=_id,
            entry_point="locotouch.single:TransportEnv",
            vector_entry_point="locotouch.vector:VectorEnv",
            kwargs={"preset": _preset},
        )
