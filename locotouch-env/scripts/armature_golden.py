#!/usr/bin/env python3
"""Golden values for the world's rotor-inertia model (`PhysicsConfig::armature_kg_m2`).

MuJoCo, the Go1 model file, no gravity, the trunk free at 1 m: every joint held at the home
pose by a stiff PD (kp 300, kd 3) except one, released from home towards home + 0.1 rad under
kp 25, kd 0. Prints, per released joint and armature, the time of the first peak of that
joint's angle (half the oscillation's period), s. MuJoCo's armature enters its generalised
mass matrix exactly, so these are the reference the rapier world's torque model is held to
(`locotouch-env/tests/physics.rs`). Needs `pip install mujoco numpy`.
"""
import re
from pathlib import Path

import mujoco
import numpy as np

MODEL = Path(__file__).resolve().parent.parent / "assets" / "go1_locotouch.xml"
HOME = np.array([-0.1, 0.9, -1.8, 0.1, 0.9, -1.8, -0.1, 0.9, -1.8, 0.1, 0.9, -1.8])


def first_peak_s(armature, joint):
    xml = re.sub(r'armature="[0-9.]+"', f'armature="{armature}"', MODEL.read_text())
    xml = xml.replace('<option timestep="0.005"/>',
                      '<option timestep="0.0005" gravity="0 0 0"/>')
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    d.qpos[0:3] = [0, 0, 1]
    d.qpos[3:7] = [1, 0, 0, 0]
    d.qpos[7:19] = HOME
    target = HOME.copy()
    target[joint] += 0.1
    kp = np.full(12, 300.0)
    kd = np.full(12, 3.0)
    kp[joint], kd[joint] = 25.0, 0.0
    last = 0.0
    for i in range(20000):
        d.ctrl[:] = kp * (target - d.qpos[7:19]) - kd * d.qvel[6:18]
        mujoco.mj_step(m, d)
        x = d.qpos[7 + joint] - HOME[joint]
        if x < last and i > 10:
            return i * m.opt.timestep
        last = x
    return float("nan")


for joint, name in [(2, "FR calf"), (1, "FR thigh"), (0, "FR hip")]:
    for a in [0.0, 0.01]:
        print(f"{name} armature {a}: first peak {first_peak_s(a, joint):.4f} s")
