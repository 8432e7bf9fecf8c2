#!/usr/bin/env python3
"""Independent "measured" Go1 recordings for the discrepancy workflow's dynamics tier.

The recordings come from MuJoCo, not from the project's rapier world: another engine (soft
contacts, generalised coordinates, the rotor inertia `armature` as the model file states it, a
2 ms step), another motion (the robot stands, then steps in place with its diagonal pairs in
turn every 0.5 s under smooth random joint offsets made of sines), another measurement model
(encoder noise and quantisation, a gyro with noise and bias). It shares with the project only
the Go1 model file's bodies and the recording format (version 1, JSON Lines).

Effects can be hidden in the recorded robot:
  --latency-s S         the motors act on targets S late (physics steps of 2 ms)
  --base-mass-kg D      D kg added to the trunk (at its centre of mass)
  --foot-friction MU    the feet's friction coefficient (the model file's is 0.8)
  --armature A          the rotor inertia of every joint, kg m^2 (the model file's is 0.01)
  --joint-damping D     viscous joint damping, N m s/rad (the model file's is 0; an effect
                        outside the dynamics tier's library, for the "unexplained" control)

The PD law and the motor limits are the real Go1's as the project models it (kp 25, kd 0.5,
the DC-motor torque-speed curve with the model file's torque limits and unitree_ros'
velocity limits), applied at every physics step from the measured state.

Usage:
  python3 tests/scripts/mujoco_go1_dynamics.py --out rec.jsonl [--seconds 20] [--seed 0] ...

Needs `pip install mujoco numpy`. Writes one recording and prints a line saying what it hid.
"""
import argparse
import json
import re
from pathlib import Path

import mujoco
import numpy as np

HERE = Path(__file__).resolve().parent
MODEL = HERE.parent.parent / "locotouch-env" / "assets" / "go1_locotouch.xml"

KP, KD = 25.0, 0.5
TORQUE_LIMIT = np.array([23.7, 23.7, 35.55] * 4)
VELOCITY_LIMIT = np.array([30.1, 30.1, 20.06] * 4)
HOME = np.array([-0.1, 0.9, -1.8, 0.1, 0.9, -1.8, -0.1, 0.9, -1.8, 0.1, 0.9, -1.8])
FEET = ["FR_foot", "FL_foot", "RR_foot", "RL_foot"]
CONTROL_DT = 0.02
PHYSICS_DT = 0.002


def build_model(armature, foot_friction, damping=0.0):
    xml = MODEL.read_text()
    # The robot collides with the ground and the object, not with itself (contype 2 against
    # conaffinity 1); the ground's friction is low so that MuJoCo's max rule gives the feet's.
    xml = xml.replace('<geom friction="0.6" condim="3" contype="1" conaffinity="1"/>',
                      '<geom friction="0.6" condim="3" contype="2" conaffinity="1"/>')
    xml = re.sub(r'armature="[0-9.]+"', f'armature="{armature}"', xml)
    xml = xml.replace('damping="0"', f'damping="{damping}"')
    xml = xml.replace('<default class="foot"><geom type="sphere" friction="0.8"/></default>',
                      f'<default class="foot"><geom type="sphere" friction="{foot_friction}"/></default>')
    xml = xml.replace('<option timestep="0.005"/>',
                      f'<option timestep="{PHYSICS_DT}" integrator="implicitfast"/>')
    extra = """
    <geom name="floor" type="plane" size="0 0 1" friction="0.05" contype="1" conaffinity="3"/>
    <body name="object" pos="0 0 0.424">
      <freejoint name="object_root"/>
      <geom name="object" type="cylinder" size="0.05 0.15" quat="0.70710678 0.70710678 0 0"
            mass="1.0" friction="0.9" contype="1" conaffinity="3"/>
    </body>
  </worldbody>"""
    xml = xml.replace("</worldbody>", extra, 1)
    return mujoco.MjModel.from_xml_string(xml)


def quat_conj(q):
    return np.array([q[0], -q[1], -q[2], -q[3]])


def quat_mul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([
        w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
        w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
    ])


def rotate(q, v):
    qv = np.concatenate([[0.0], v])
    return quat_mul(quat_mul(q, qv), quat_conj(q))[1:]


def motor_torque(q_target, q, dq):
    tau = KP * (q_target - q) - KD * dq
    r = dq / VELOCITY_LIMIT
    hi = np.clip(TORQUE_LIMIT * (1.0 - r), 0.0, TORQUE_LIMIT)
    lo = np.clip(TORQUE_LIMIT * (-1.0 - r), -TORQUE_LIMIT, 0.0)
    return np.clip(tau, lo, hi)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--latency-s", type=float, default=0.0)
    ap.add_argument("--base-mass-kg", type=float, default=0.0)
    ap.add_argument("--foot-friction", type=float, default=0.8)
    ap.add_argument("--armature", type=float, default=0.01)
    ap.add_argument("--joint-damping", type=float, default=0.0)
    ap.add_argument("--no-base-velocity", action="store_true",
                    help="leave base_lin_vel out, as a real Go1's recording does")
    a = ap.parse_args()

    m = build_model(a.armature, a.foot_friction, a.joint_damping)
    trunk = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "trunk")
    m.body_mass[trunk] += a.base_mass_kg
    d = mujoco.MjData(m)
    floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    feet = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f) for f in FEET]
    obj = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "object")
    jnt_q = np.array([m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)]
                      for n in [f"{l}_{p}_joint" for l in ["FR", "FL", "RR", "RL"]
                                for p in ["hip", "thigh", "calf"]]])
    jnt_v = np.array([m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)]
                      for n in [f"{l}_{p}_joint" for l in ["FR", "FL", "RR", "RL"]
                                for p in ["hip", "thigh", "calf"]]])
    d.qpos[:] = 0
    d.qpos[0:3] = [0, 0, 0.30]
    d.qpos[3:7] = [1, 0, 0, 0]
    d.qpos[jnt_q] = HOME
    oq = m.jnt_qposadr[m.body_jntadr[obj]]
    d.qpos[oq:oq + 3] = [0.0, 0.0, 0.30 + 0.093 + 0.052]
    d.qpos[oq + 3:oq + 7] = [1, 0, 0, 0]
    mujoco.mj_forward(m, d)

    rng = np.random.default_rng(a.seed)
    delay = int(round(a.latency_s / PHYSICS_DT))
    sub = int(round(CONTROL_DT / PHYSICS_DT))
    history = []
    force = np.zeros(6)

    def physics_step(target):
        history.append(target.copy())
        while len(history) > delay + 1:
            history.pop(0)
        applied = history[0]
        q, dq = d.qpos[jnt_q], d.qvel[jnt_v]
        d.ctrl[:] = motor_torque(applied, q, dq)
        mujoco.mj_step(m, d)
        contact = np.zeros(4)
        for i in range(d.ncon):
            c = d.contact[i]
            g = {c.geom1, c.geom2}
            if floor not in g:
                continue
            for k, f in enumerate(feet):
                if f in g:
                    mujoco.mj_contactForce(m, d, i, force)
                    contact[k] += abs(force[0])
        return contact

    # Settle standing for 1.5 s.
    for _ in range(int(1.5 / PHYSICS_DT)):
        physics_step(HOME)

    # Smooth random offsets: three sines per joint with random phases and periods 0.4-1.5 s.
    amp = np.array([0.04, 0.12, 0.12] * 4)
    periods = rng.uniform(0.4, 1.5, size=(3, 12))
    phases = rng.uniform(0, 2 * np.pi, size=(3, 12))
    weights = rng.dirichlet(np.ones(3), size=12).T
    gyro_bias = rng.normal(0, 0.005, 3)
    step_period = 0.5

    n = int(round(a.seconds / CONTROL_DT))
    out = open(a.out, "w")
    header = {"format": "locotouch-recording", "version": 1, "sensor": "go1_back_17x13",
              "object": {"shape": "cylinder", "radius": 0.05, "length": 0.3, "mass": 1.0},
              "rate_hz": 1.0 / CONTROL_DT}
    out.write(json.dumps(header) + "\n")
    q_target = HOME.copy()
    for i in range(n):
        t = i * CONTROL_DT
        ramp = min(1.0, t / 1.0)
        offset = ramp * amp * np.sum(weights * np.sin(2 * np.pi * t / periods + phases), axis=0)
        phase = 2 * np.pi * t / step_period
        lift = np.array([max(0.0, np.sin(phase + (0 if leg in (0, 3) else np.pi)))
                         for leg in range(4)]) * ramp
        step = np.zeros(12)
        step[1::3] = 0.25 * lift
        step[2::3] = -0.5 * lift
        q_target = HOME + step + offset
        contact = np.zeros(4)
        for _ in range(sub):
            contact = np.maximum(contact, physics_step(q_target))
        base_q = d.qpos[3:7].copy()
        inv = quat_conj(base_q)
        q = d.qpos[jnt_q] + rng.normal(0, 0.0015, 12)
        q = np.round(q / 2e-4) * 2e-4  # encoder quantisation
        dq = d.qvel[jnt_v] + rng.normal(0, 0.04, 12)
        # Free-joint velocities: linear in the world, angular in the body frame.
        lin_b = rotate(inv, d.qvel[0:3])
        ang_b = d.qvel[3:6] + gyro_bias + rng.normal(0, 0.01, 3)
        grav_b = rotate(inv, np.array([0.0, 0.0, -1.0]))
        op = d.qpos[oq:oq + 3] - d.qpos[0:3]
        o_pos = rotate(inv, op)
        o_quat = quat_mul(inv, d.qpos[oq + 3:oq + 7])
        frame = {
            "t": round(t + CONTROL_DT, 6),
            "object_in_base": [*o_pos.tolist(), *o_quat.tolist()],
            "taxels": "0" * 221,
            "q": q.tolist(),
            "dq": dq.tolist(),
            "q_target": q_target.tolist(),
            "base_ang_vel": ang_b.tolist(),
            "gravity": grav_b.tolist(),
            "cmd": [0.0, 0.0, 0.0],
            "foot_contact": [bool(c > 1.0) for c in contact],
        }
        if not a.no_base_velocity:
            frame["base_lin_vel"] = lin_b.tolist()
        out.write(json.dumps(frame) + "\n")
    out.close()
    print(f"wrote {n} frames to {a.out}: latency {a.latency_s} s, base mass {a.base_mass_kg:+} kg, "
          f"foot friction {a.foot_friction}, armature {a.armature} kg m^2, "
          f"joint damping {a.joint_damping} N m s/rad, seed {a.seed}")


if __name__ == "__main__":
    main()
