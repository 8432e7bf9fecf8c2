"""Writes ../assets/go1_locotouch.xml: the Go1 with the LocoTouch back cover, as MJCF.

Facts (reference/go1.md): MuJoCo Menagerie masses, CoMs and principal inertias (quat +
diaginertia; the left and rear legs mirror the published right/front frames), kinematic
offsets, joint axes and ranges, torque limits 23.7 / 23.7 / 35.55 N m, armature 0.01. The back
cover follows the authors' URDF template (reference/official-implementation.md 1.1): back
plate 0.25 x 0.174 x 0.01 m (0.4 kg) with its top face at z = 0.093 m, the mid box
0.25 x 0.194 x 0.083 m (0.1 kg) at z = 0.0415 m and two side rails (r 0.01 m, length 0.25 m)
at y = +-0.087 m, z = 0.083 m. Their masses are lumped into the trunk's inertial (the authors
merge fixed joints too), so the file needs no extra bodies.

Joint damping, frictionloss and MuJoCo's position servos are left out: the environment applies
explicit PD torques (kp 25, kd 0.5) itself. Run: python3 make_go1_model.py
"""
import numpy as np

def quat_to_mat(q):
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])

def mirror_quat(q, axis):
    """Principal frame reflected across the plane normal to `axis` ('y': left/right, 'x': front/rear)."""
    w, x, y, z = q
    return (w, -x, y, -z) if axis == "y" else (w, x, -y, -z)

def box_inertia(m, size):
    a, b, c = size
    return m / 12.0 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])

# Trunk (Menagerie) + back plate + mid box lumped into one inertial.
parts = [
    (5.204, np.array([0.0223, 0.002, -0.0005]),
     quat_to_mat(np.array([-0.00342088, 0.705204, 0.000106698, 0.708996])) @ np.diag([0.0716565, 0.0630105, 0.0168101])
     @ quat_to_mat(np.array([-0.00342088, 0.705204, 0.000106698, 0.708996])).T),
    (0.4, np.array([0.0, 0.0, 0.088]), box_inertia(0.4, (0.25, 0.174, 0.01))),
    (0.1, np.array([0.0, 0.0, 0.0415]), box_inertia(0.1, (0.25, 0.194, 0.083))),
]
m_tot = sum(p[0] for p in parts)
com = sum(p[0] * p[1] for p in parts) / m_tot
inertia = np.zeros((3, 3))
for m, c, i in parts:
    d = c - com
    inertia += i + m * (np.dot(d, d) * np.eye(3) - np.outer(d, d))
full = f"{inertia[0,0]:.9g} {inertia[1,1]:.9g} {inertia[2,2]:.9g} {inertia[0,1]:.9g} {inertia[0,2]:.9g} {inertia[1,2]:.9g}"

# Capsules are written as pos / quat / half-length rather than `fromto` (the same segments as the
# Menagerie's thigh (-0.02, 0, 0)-(-0.02, 0, -0.16) and calf (0, 0, 0)-(0.02, 0, -0.13)).
_calf_theta = np.arctan2(-0.02, 0.13)
CALF_HALF = 0.5 * np.hypot(0.02, 0.13)
CALF_QUAT = f"{np.cos(_calf_theta / 2):.9g} 0 {np.sin(_calf_theta / 2):.9g} 0"
HIP_Q = (0.507341, 0.514169, 0.495027, 0.482891)   # FR
THIGH_Q = (0.65243, -0.0272313, 0.0775126, 0.753383)  # right legs
CALF_Q = (0.691246, 0.00357467, 0.00511118, 0.722592)

def fmt(v):
    return " ".join(f"{x:.9g}" for x in v)

def leg(name, hx, hy):
    left = hy > 0
    front = hx > 0
    s = 1 if left else -1
    hip_q = HIP_Q
    if left:
        hip_q = mirror_quat(hip_q, "y")
    if not front:
        hip_q = mirror_quat(hip_q, "x")
    thigh_q = mirror_quat(THIGH_Q, "y") if left else THIGH_Q
    calf_q = mirror_quat(CALF_Q, "y") if left else CALF_Q
    hip_com = (-0.0049166 if front else 0.0049166, -s * 0.00762615, -8.865e-05)
    return f'''
      <body name="{name}_hip" pos="{hx} {hy} 0">
        <inertial pos="{fmt(hip_com)}" quat="{fmt(hip_q)}" mass="0.68" diaginertia="0.000734064 0.000468438 0.000398719"/>
        <joint class="abduction" name="{name}_hip_joint"/>
        <geom class="hip" name="{name}_hip" size="0.046 0.02" pos="0 {s * 0.045} 0" quat="1 1 0 0" type="cylinder"/>
        <body name="{name}_thigh" pos="0 {s * 0.08} 0">
          <inertial pos="-0.00304722 {-s * 0.019315} -0.0305004" quat="{fmt(thigh_q)}" mass="1.009" diaginertia="0.00478717 0.00460903 0.000709268"/>
          <joint class="thigh" name="{name}_thigh_joint"/>
          <geom class="limb" name="{name}_thigh" size="0.015 0.08" pos="-0.02 0 -0.08"/>
          <body name="{name}_calf" pos="0 0 -0.213">
            <inertial pos="0.00429862 0.000976676 -0.146197" quat="{fmt(calf_q)}" mass="0.195862" diaginertia="0.00149767 0.00148468 3.58427e-05"/>
            <joint class="calf" name="{name}_calf_joint"/>
            <geom class="limb" name="{name}_calf" size="0.01 {CALF_HALF:.6f}" pos="0.01 0 -0.065" quat="{CALF_QUAT}"/>
            <geom class="foot" name="{name}_foot" size="0.023" pos="0 0 -0.213"/>
          </body>
        </body>
      </body>'''

legs = [("FR", 0.1881, -0.04675), ("FL", 0.1881, 0.04675), ("RR", -0.1881, -0.04675), ("RL", -0.1881, 0.04675)]
acts = "\n".join(f'    <motor class="{c}" name="{n}_{j}" joint="{n}_{j}_joint"/>'
                 for n, _, _ in legs for c, j in (("abduction", "hip"), ("thigh", "thigh"), ("calf", "calf")))
xml = f'''<!-- Generated by scripts/make_go1_model.py; edit the script, not this file. -->
<!-- Unitree Go1 (MuJoCo Menagerie masses and inertias) with the LocoTouch back cover. -->
<mujoco model="go1_locotouch">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.005"/>
  <default>
    <geom friction="0.6" condim="3" contype="1" conaffinity="1"/>
    <joint axis="0 1 0" damping="0" armature="0.01"/>
    <motor ctrlrange="-23.7 23.7"/>
    <default class="abduction"><joint axis="1 0 0" range="-0.863 0.863"/></default>
    <default class="thigh"><joint range="-0.686 4.501"/></default>
    <default class="calf"><joint range="-2.818 -0.888"/><motor ctrlrange="-35.55 35.55"/></default>
    <default class="hip"><geom type="cylinder"/></default>
    <default class="limb"><geom type="capsule"/></default>
    <default class="foot"><geom type="sphere" friction="0.8"/></default>
    <default class="cover"><geom type="box"/></default>
  </default>
  <worldbody>
    <body name="trunk" pos="0 0 0.28">
      <inertial pos="{fmt(com)}" mass="{m_tot:.9g}" fullinertia="{full}"/>
      <freejoint name="root"/>
      <geom name="trunk" type="box" size="0.125 0.04 0.057"/>
      <geom class="cover" name="back_plate" size="0.125 0.087 0.005" pos="0 0 0.088"/>
      <geom class="cover" name="back_mid" size="0.125 0.097 0.0415" pos="0 0 0.0415"/>
      <geom name="left_rail" type="capsule" size="0.01 0.125" pos="0 0.087 0.083" quat="0.70710678 0 0.70710678 0"/>
      <geom name="right_rail" type="capsule" size="0.01 0.125" pos="0 -0.087 0.083" quat="0.70710678 0 0.70710678 0"/>
      {"".join(leg(*l) for l in legs)}
    </body>
  </worldbody>
  <actuator>
{acts}
  </actuator>
  <keyframe>
    <key name="home" qpos="0 0 0.28 1 0 0 0 -0.1 0.9 -1.8 0.1 0.9 -1.8 -0.1 0.9 -1.8 0.1 0.9 -1.8"/>
  </keyframe>
</mujoco>
'''
open(__file__.rsplit("/", 2)[0] + "/assets/go1_locotouch.xml", "w").write(xml)
print(f"trunk + cover: {m_tot:.4f} kg, CoM {com}, robot total {m_tot + 4 * (0.68 + 1.009 + 0.195862):.4f} kg")
