"""Type stubs of the native module `locotouch._locotouch` (built from python/src by maturin)."""

from os import PathLike
from typing import Any

import numpy as np
import numpy.typing as npt

__version__: str
RAPIER_BUILD: str

class ConfigError(ValueError):
    """A configuration the Rust side refused (the message names the field)."""

class ClosedError(RuntimeError):
    """The environment was closed."""

def preset_config_json(preset: str) -> str: ...
def resolve_config_json(preset: str, overrides: str | None = None) -> str: ...
def preset_names() -> list[tuple[str, str]]: ...

class NativeBatchEnv:
    actor: npt.npt.NDArray[np.float32]
    critic: npt.npt.NDArray[np.float32]
    tactile: npt.npt.NDArray[np.float32]
    reward: npt.npt.NDArray[np.float32]
    terms: npt.npt.NDArray[np.float32]
    terminated: npt.NDArray[np.bool_]
    truncated: npt.NDArray[np.bool_]
    final_actor: npt.npt.NDArray[np.float32]
    final_critic: npt.npt.NDArray[np.float32]
    final_tactile: npt.npt.NDArray[np.float32]
    termination: npt.NDArray[np.int8]
    episode_steps: npt.NDArray[np.uint32]
    num_envs: int
    seed: int
    config_json: str
    dims: tuple[int, int, int, int, int]
    tactile_shape: tuple[int, int, int]
    max_episode_steps: int
    policy_dt_s: float
    action_clip: float
    reward_term_names: list[str]
    non_finite_resets: int
    closed: bool
    def __init__(
        self,
        config_json: str,
        num_envs: int,
        seed: int = 0,
        num_threads: int | None = None,
        keep_final_observations: bool = True,
    ) -> None: ...
    @staticmethod
    def termination_names() -> list[str]: ...
    def commands(self) -> npt.npt.NDArray[np.float32]: ...
    def set_commands(self, commands: npt.npt.NDArray[np.float32]) -> None: ...
    def episode_lengths(self) -> npt.NDArray[np.uint32]: ...
    def set_episode_lengths(self, steps: npt.NDArray[np.uint32]) -> None: ...
    def reset(self, random_lengths: bool = False) -> None: ...
    def reseed(self, seed: int) -> None: ...
    def step(self, actions: npt.npt.NDArray[np.float32]) -> None: ...
    def close(self) -> None: ...

class NativePolicy:
    kind: str
    dir: str
    checkpoint: str
    env_config_json: str
    recipe_json: str
    def __init__(
        self, dir: str | PathLike[str], checkpoint: str | PathLike[str] | None = None, num_threads: int = 1
    ) -> None: ...
    def act(
        self,
        actor: npt.npt.NDArray[np.float32],
        tactile: npt.npt.NDArray[np.float32] | None = None,
        episode_start: npt.NDArray[np.bool_] | None = None,
    ) -> npt.npt.NDArray[np.float32]: ...
    def evaluate(self, eval_json: str | None = None) -> str: ...

def unpack_shipped(name: str, dir: str | PathLike[str]) -> str: ...
def tactile_map(
    shape_json: str,
    object_in_base: list[float],
    mass_kg: float,
    taxel_model: str = "expanded",
    replay_json: str | None = None,
) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.float64], str]: ...
def f_sym(
    t: npt.NDArray[np.float64],
    t_prev: npt.NDArray[np.float64],
    t_prev_other: npt.NDArray[np.float64],
    params_json: str | None = None,
) -> npt.NDArray[np.float64]: ...

class NativeGaitReward:
    config_json: str
    memory_s: list[float]
    def __init__(self, config_json: str | None = None) -> None: ...
    def advance(self, contacts: list[bool], dt_s: float) -> None: ...
    def evaluate(
        self,
        command: list[float],
        lin_vel_error_xy_m_s: float,
        ang_vel_error_z_rad_s: float,
        object_xy_in_yaw_frame_m: list[float] | None = None,
    ) -> str: ...
    def reset(self) -> None: ...

def read_recording(path: str | PathLike[str]) -> tuple[str, dict[str, Any]]: ...
def write_recording(path: str | PathLike[str], header_json: str, columns: dict[str, Any]) -> int: ...
def diagnose_recording(
    path: str | PathLike[str], config_json: str | None = None, baseline_json: str | None = None
) -> str: ...

def train_recipe_json(task: str = "teacher", overrides: str | None = None) -> str: ...
def iteration_seed(seed: int, iteration: int) -> int: ...
def worker_seed(seed: int, worker: int) -> int: ...
def write_training_logs(dir: str | PathLike[str], logs: list[dict[str, Any]]) -> None: ...
def read_training_logs(path: str | PathLike[str]) -> list[dict[str, Any]]: ...

class NativePpoWorker:
    def __init__(
        self,
        recipe_json: str,
        worker: int = 0,
        envs: int | None = None,
        num_threads: int | None = None,
    ) -> None: ...
    @property
    def num_envs(self) -> int: ...
    @property
    def steps_per_env(self) -> int: ...
    def collect(self, weights: npt.NDArray[np.float32], seed: int) -> dict[str, Any]: ...
    def env_state(self) -> str | None: ...
    def restore_env_state(self, state: str) -> None: ...
    def restart(self) -> None: ...

class NativePpoLearner:
    def __init__(
        self, recipe_json: str, window: int = 200, num_threads: int | None = None
    ) -> None: ...
    def weights(self) -> npt.NDArray[np.float32]: ...
    @property
    def num_params(self) -> int: ...
    def learn(self, parts: list[dict[str, Any]], seed: int) -> list[tuple[str, float]]: ...
    def save(
        self, path: str | PathLike[str], metadata: dict[str, str], env_state: str | None = None
    ) -> None: ...
    def restore(self, path: str | PathLike[str]) -> dict[str, str]: ...
