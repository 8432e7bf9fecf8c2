"""The tactile model, the gait reward, recordings and the discrepancy workflow, for notebooks."""

from __future__ import annotations

import json
import os
from typing import Any, Mapping, Sequence

import numpy as np

from . import _locotouch as _native
from ._config import ConfigLike, _to_json


def tactile_map(
    shape: Mapping[str, Any],
    object_in_base: Sequence[float],
    mass_kg: float,
    taxel_model: str = "expanded",
    replay: ConfigLike = None,
) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """The taxel map of an object resting on the Go1's back (the physics-free replay).

    `shape`: `{"shape": "cylinder", "radius": 0.05, "length": 0.3}`, `{"shape": "box",
    "size": [x, y, z]}` or `{"shape": "sphere", "radius": r}` (m; a cylinder's axis is its
    local y, across the back at identity). `object_in_base`: `[x, y, z, qw, qx, qy, qz]` in
    the base frame (m). `taxel_model`: `intersect`, `filtered` or `expanded` (the paper's
    three). `replay`: the replay's settings over their defaults (bed stiffness, sampling...).

    Returns the binary map `(17, 13)` (row 0 at the front, column 0 on the robot's left), the
    taxel forces `(17, 13)` in N, and the replay's figures (`load_n`, `sink_depth_m`,
    `contact_area_m2`, `samples_in_contact`).
    """
    pose = [float(v) for v in object_in_base]
    if len(pose) != 7:
        raise ValueError(f"object_in_base: {len(pose)} values; expected [x, y, z, qw, qx, qy, qz]")
    bits, forces, info = _native.tactile_map(
        json.dumps(dict(shape)), pose, float(mass_kg), taxel_model, _to_json("replay", replay)
    )
    return bits, forces, json.loads(info)


def f_sym(t: Any, t_prev: Any, t_prev_other: Any, params: ConfigLike = None) -> np.ndarray:
    """The symmetricity function f_sym(t; t_prev, t_prev_other) of the paper (s), broadcast
    over its arguments; `params` over the defaults (the ramp, t_tol...)."""
    a, b, c = np.broadcast_arrays(
        np.asarray(t, dtype=np.float64),
        np.asarray(t_prev, dtype=np.float64),
        np.asarray(t_prev_other, dtype=np.float64),
    )
    out = _native.f_sym(
        np.ascontiguousarray(a.ravel()),
        np.ascontiguousarray(b.ravel()),
        np.ascontiguousarray(c.ravel()),
        _to_json("params", params),
    )
    return out.reshape(a.shape)


class GaitReward:
    """The adaptive symmetricity gait reward r_gait of one robot.

    Call `advance(contacts, dt_s)` at every physics step with the feet's contacts (FR, FL,
    RR, RL) and `evaluate(command, ...)` once per policy step; it returns the reward's terms
    (`gait`, `diagonal`, `lateral`, `stance`, `alpha_task`, `f_sym`)."""

    def __init__(self, config: ConfigLike = None) -> None:
        self._native = _native.NativeGaitReward(_to_json("gait config", config))

    @property
    def config(self) -> dict[str, Any]:
        """The reward's parameters."""
        return json.loads(self._native.config_json)

    @property
    def memory_s(self) -> tuple[float, float, float, float]:
        """Each foot's remembered swing time, s."""
        return tuple(self._native.memory_s)  # type: ignore[return-value]

    def advance(self, contacts: Sequence[bool], dt_s: float) -> None:
        """One physics step of `dt_s` seconds."""
        c = [bool(v) for v in contacts]
        if len(c) != 4:
            raise ValueError(f"contacts: {len(c)} values; expected 4 (FR, FL, RR, RL)")
        self._native.advance(c, float(dt_s))

    def evaluate(
        self,
        command: Sequence[float],
        lin_vel_error_xy_m_s: float = 0.0,
        ang_vel_error_z_rad_s: float = 0.0,
        object_xy_in_yaw_frame_m: Sequence[float] | None = None,
    ) -> dict[str, Any]:
        """The reward of one policy step under `command` (vx, vy m/s, wz rad/s)."""
        cmd = [float(v) for v in command]
        if len(cmd) != 3:
            raise ValueError(f"command: {len(cmd)} values; expected (vx, vy, wz)")
        obj = None if object_xy_in_yaw_frame_m is None else [float(v) for v in object_xy_in_yaw_frame_m]
        return json.loads(
            self._native.evaluate(cmd, float(lin_vel_error_xy_m_s), float(ang_vel_error_z_rad_s), obj)
        )

    def reset(self) -> None:
        """Forgets the gait history (a new episode)."""
        self._native.reset()


def read_recording(path: str | os.PathLike[str]) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Reads a recording (`locotouch_env::recording`: what `locotouch-go1`'s deployment
    writes on the real and the simulated robot) into its header (`sensor`, `object`,
    `mass_kg`, `rate_hz`) and its frames as columns: `t_s` `(F,)`, `object_in_base`
    `(F, 7)`, `taxels` `(F, 17, 13)` bool, and the optional fields present (`q`, `dq`,
    `q_target`, `base_ang_vel`, `gravity`, `base_lin_vel`, `cmd`, `foot_contact`; where
    only some frames have one, `<field>_present` says which)."""
    header, columns = _native.read_recording(os.fspath(path))
    return json.loads(header), dict(columns)


def write_recording(
    path: str | os.PathLike[str], header: Mapping[str, Any], columns: Mapping[str, Any]
) -> int:
    """Writes a recording from a header and columns as `read_recording` returns them (an
    optional field's row of NaN leaves it out of that frame). Returns the frames written."""
    cols: dict[str, Any] = {}
    for k, v in columns.items():
        if k in ("taxels", "foot_contact", "foot_contact_present"):
            cols[k] = np.ascontiguousarray(v, dtype=np.bool_)
        elif k.endswith("_present"):
            continue
        else:
            cols[k] = np.ascontiguousarray(v, dtype=np.float64)
    for k, present in columns.items():
        if k.endswith("_present") and k != "foot_contact_present" and k[: -len("_present")] in cols:
            field = cols[k[: -len("_present")]].copy()
            field[~np.asarray(present, dtype=np.bool_)] = np.nan
            cols[k[: -len("_present")]] = field
    return _native.write_recording(os.fspath(path), json.dumps(dict(header)), cols)


def diagnose(
    path: str | os.PathLike[str],
    config: ConfigLike = None,
    baseline: ConfigLike = None,
) -> dict[str, Any]:
    """The discrepancy workflow's sensor tier on a recording: the object's recorded poses
    replayed through the sensor model `baseline` (the paper's skin, over its defaults) and
    compared with the recorded maps. Returns the report: `effects` (the effects it names,
    with their parameters), `gap_before` and `gap_after` (the held-out disagreement),
    `unexplained`, the steps it took and the candidates it rejected. `config`: the
    diagnosis's settings over their defaults (`bootstrap`, `calibrate`, ...)."""
    return json.loads(
        _native.diagnose_recording(
            os.fspath(path), _to_json("diagnosis config", config), _to_json("sensor model", baseline)
        )
    )
