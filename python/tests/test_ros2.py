"""The ROS 2 bridge against an independent DDS implementation: Eclipse Cyclone DDS (the
`cyclonedds` Python binding, the middleware of ROS 2's default RMW on Humble) subscribes to the
deployment's topics with the ROS 2 type names and IDL written here from the `.msg` files, and
publishes `cmd_vel` that moves the simulated Go1; a flood and malformed payloads on `cmd_vel`
leave the deployment's safety as it is.

Runs in a network namespace of its own (scripts/test_python.sh:
`unshare --net --map-root-user python3 scripts/loopback_netns.py --veth ...`): besides `lo` it
has a veth pair with multicast on, as a robot's network card would, and the test reads its
packet counters to show that the bridge (`--ros2-loopback`) and the Cyclone peer (unicast on
127.0.0.1) sent nothing there, and that a participant left to ROS 2's default discovery does.
"""

from __future__ import annotations

import json
import os
import random
import subprocess
import threading
import time
from pathlib import Path

import pytest

from conftest import ROOT, rust_example

IN_NETNS = os.environ.get("LOCOTOUCH_NETNS_VETH") is not None
if not IN_NETNS:
    pytest.skip(
        "needs the network namespace of scripts/loopback_netns.py --veth (scripts/test_python.sh)",
        allow_module_level=True,
    )

pytest.importorskip("cyclonedds")
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.qos import Policy, Qos  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from cyclonedds.util import duration  # noqa: E402
from ros2_idl import (  # noqa: E402
    Garbage, Image, Imu, JointState, Odometry, String, Twist, UInt8MultiArray, Vector3,
    use_loopback,
)

use_loopback()
JOINTS = [f"{leg}_{j}_joint" for leg in ("FR", "FL", "RR", "RL") for j in ("hip", "thigh", "calf")]
STUDENT = ROOT / "models" / "student" / "student.safetensors"


SENSOR_TOPICS = {
    "rt/joint_states": JointState,
    "rt/imu/data": Imu,
    "rt/tactile/image": Image,
    "rt/foot_contacts": UInt8MultiArray,
    "rt/odom": Odometry,
}
BEST_EFFORT = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(100))
LATCHED = Qos(
    Policy.Reliability.Reliable(duration(milliseconds=100)),
    Policy.Durability.TransientLocal,
    Policy.History.KeepLast(1),
)
# XCDR1 (what ROS 2's RMWs and RustDDS read).
XCDR1 = Qos(
    Policy.Reliability.BestEffort,
    Policy.DataRepresentation(use_cdrv0_representation=True),
)


def veth_packets() -> dict[str, tuple[int, int]]:
    """(rx, tx) packets of every interface but the loopback, in this network namespace
    (/proc/net/dev is the process's namespace's; /sys/class/net is the mounter's)."""
    out = {}
    for line in Path("/proc/net/dev").read_text().splitlines()[2:]:
        name, fields = line.split(":", 1)
        name, fields = name.strip(), fields.split()
        if name != "lo":
            out[name] = (int(fields[1]), int(fields[9]))
    return out


class Collector:
    """Cyclone readers on every topic of the bridge, drained by a thread while the run lasts."""

    def __init__(self, domain: int):
        self.dp = DomainParticipant(domain)
        self.readers = {
            name: DataReader(self.dp, Topic(self.dp, name, ty), qos=BEST_EFFORT)
            for name, ty in SENSOR_TOPICS.items()
        }
        self.mode_topic = Topic(self.dp, "rt/supervisor/mode", String)
        self.readers["rt/supervisor/mode"] = DataReader(self.dp, self.mode_topic, qos=LATCHED)
        self.types = {**SENSOR_TOPICS, "rt/supervisor/mode": String}
        self.samples: dict[str, list] = {name: [] for name in self.readers}
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while not self.stop.is_set():
            for name, reader in self.readers.items():
                for s in reader.take(N=100):
                    # (Cyclone also hands over the instance's state changes, as
                    # InvalidSample, when the bridge's writers go away.)
                    if isinstance(s, self.types[name]):
                        self.samples[name].append((time.monotonic(), s))
            time.sleep(0.005)

    def modes(self) -> list[str]:
        return [s.data for _, s in self.samples["rt/supervisor/mode"]]

    def close(self) -> None:
        self.stop.set()
        self.thread.join()


def deploy(domain: int, d: Path, seconds: float, extra: list[str]) -> subprocess.Popen:
    return subprocess.Popen(
        [str(rust_example("deploy")), "--robot", "sim", "--seconds", str(seconds),
         "--ros2", "--ros2-loopback", "--ros2-domain", str(domain),
         "--record", str(d / "run.jsonl"), "--report", str(d / "report.json"), *extra],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )


def finish(proc: subprocess.Popen, timeout: float = 120) -> str:
    out, _ = proc.communicate(timeout=timeout)
    assert proc.returncode == 0, out
    return out


def recording(d: Path) -> list[dict]:
    lines = (d / "run.jsonl").read_text().splitlines()
    return [json.loads(line) for line in lines[1:]]


@pytest.fixture(scope="module")
def bridged_run(tmp_path_factory) -> dict:
    """The deployment on the simulated Go1 bridged to ROS 2, Cyclone subscribed throughout."""
    d = tmp_path_factory.mktemp("ros2")
    before = veth_packets()
    collector = Collector(domain=21)
    proc = deploy(21, d, 9, [])
    # A subscriber that joins late, once the policy runs, still gets the mode (reliable,
    # transient local: the writer keeps the last one).
    deadline = time.monotonic() + 60
    while "Policy" not in collector.modes() and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.3)
    late_reader = DataReader(collector.dp, collector.mode_topic, qos=LATCHED)
    time.sleep(0.5)
    late = [m.data for m in late_reader.take(N=5) if isinstance(m, String)]
    out = finish(proc)
    collector.close()
    after = veth_packets()
    return {
        "dir": d, "stdout": out, "samples": collector.samples, "late": late,
        "frames": recording(d), "report": json.loads((d / "report.json").read_text()),
        "packets": (before, after), "dp": collector.dp,
    }


def frames_by_position(frames: list[dict]) -> dict:
    return {tuple(f["q"]): f for f in frames}


def test_cyclone_receives_every_topic_with_the_recordings_values(bridged_run):
    s, frames, report = bridged_run["samples"], bridged_run["frames"], bridged_run["report"]
    seconds = report["seconds"]
    by_q = frames_by_position(frames)
    # Every sensor topic at the bridge's 50 Hz over the run (policy and idle ticks alike).
    for name in SENSOR_TOPICS:
        assert len(s[name]) >= 0.8 * 50 * (seconds - 1.0), (name, len(s[name]), seconds)
    bridge = report["ros2"]["bridge"]
    assert bridge["dropped"] == 0 and bridge["errors"] == 0, bridge
    # Joint states: the URDF's names; in the policy modes each one is a recorded frame's
    # joints, exactly (the recording holds policy steps only).
    matched = []
    for _, js in s["rt/joint_states"]:
        assert list(js.name) == JOINTS
        f = by_q.get(tuple(js.position))
        if f is not None:
            assert list(js.velocity) == f["dq"]
            matched.append((js.header.stamp.sec * 10**9 + js.header.stamp.nanosec, f))
    assert len(matched) >= 0.8 * len(frames), (len(matched), len(frames))
    # The stamps are the run's clock: stamp - t_s is one constant (to a microsecond).
    offsets = [ns - round(f["t"] * 1e9) for ns, f in matched]
    assert max(offsets) - min(offsets) < 2_000, (min(offsets), max(offsets))
    offset = offsets[0]
    by_stamp = {round(f["t"] * 1e9) + offset: f for f in frames}

    def frame_at(header):
        ns = header.stamp.sec * 10**9 + header.stamp.nanosec
        return next((by_stamp[k] for k in (ns, ns - 1, ns + 1) if k in by_stamp), None)

    checked = {"imu": 0, "image": 0, "contacts": 0}
    for _, m in s["rt/imu/data"]:
        assert m.header.frame_id == "base"
        f = frame_at(m.header)
        if f is not None:
            w = m.angular_velocity
            assert [w.x, w.y, w.z] == f["base_ang_vel"]
            checked["imu"] += 1
    for _, m in s["rt/tactile/image"]:
        assert (m.height, m.width, m.step, m.encoding) == (17, 13, 13, "mono8")
        assert m.header.frame_id == "tactile"
        f = frame_at(m.header)
        if f is not None:
            assert list(m.data) == [255 if c == "1" else 0 for c in f["taxels"]]
            checked["image"] += 1
    for _, m in s["rt/foot_contacts"]:
        assert m.layout.dim[0].label == "FR,FL,RR,RL" and len(m.data) == 4
    # Contacts have no header: each message equals the frame of the joint state sent with it
    # (same step, same order on the wire).
    contacts = [list(m.data) for _, m in s["rt/foot_contacts"]]
    assert [1, 1, 1, 1] in contacts
    for (_, js), (_, c) in zip(s["rt/joint_states"], s["rt/foot_contacts"]):
        f = by_q.get(tuple(js.position))
        if f is not None:
            if list(c.data) == [int(b) for b in f["foot_contact"]]:
                checked["contacts"] += 1
    for name, n in checked.items():
        assert n >= 0.5 * len(frames), (name, n, len(frames))
    # Odometry: the simulator's base pose in odom, standing height during the policy.
    odom = [m for _, m in s["rt/odom"]]
    assert all(m.header.frame_id == "odom" and m.child_frame_id == "base" for m in odom)
    assert max(m.pose.pose.position.z for m in odom) > 0.2
    # The supervisor's modes in their order, the late subscriber's the last one.
    distinct = []
    for m in bridged_run["samples"]["rt/supervisor/mode"]:
        if not distinct or distinct[-1] != m[1].data:
            distinct.append(m[1].data)
    for mode in ("StandUp", "Stand", "ZeroCommandPolicy", "Policy", "LieDown"):
        assert mode in distinct, distinct
    assert bridged_run["late"][:1] == ["Policy"], bridged_run["late"]


def test_nothing_left_the_loopback_and_default_discovery_would_have(bridged_run):
    before, after = bridged_run["packets"]
    assert before, "the namespace has no veth pair"
    assert after == before, (before, after)
    # Control: Cyclone with its default configuration (multicast on every interface) puts
    # packets on the veth pair at once; the check above could fail.
    env = {k: v for k, v in os.environ.items() if k != "CYCLONEDDS_URI"}
    script = (
        "import time\n"
        "from cyclonedds.domain import DomainParticipant\n"
        "dp = DomainParticipant(0)\n"
        "time.sleep(1.0)\n"
    )
    subprocess.run(["python3", "-c", script], env=env, check=True, timeout=60)
    assert veth_packets() != after


def test_cmd_vel_from_cyclone_moves_the_go1_and_floods_and_garbage_change_nothing(tmp_path):
    """Stand up, policy (the D-pad from the simulator's script), then on cmd_vel: 1.5 s of a
    flood (small forward twists as fast as Cyclone writes them, a NaN twist every 50,
    payloads that cannot decode), 4 s of 0.3 m/s forward at 20 Hz, silence."""
    domain = 22
    dp = DomainParticipant(domain)
    twist_writer = DataWriter(dp, Topic(dp, "rt/cmd_vel", Twist), qos=XCDR1)
    dp_garbage = DomainParticipant(domain)
    garbage_writer = DataWriter(dp_garbage, Topic(dp_garbage, "rt/cmd_vel", Garbage), qos=XCDR1)
    mode_reader = DataReader(dp, Topic(dp, "rt/supervisor/mode", String), qos=LATCHED)
    odom_reader = DataReader(dp, Topic(dp, "rt/odom", Odometry), qos=BEST_EFFORT)
    proc = deploy(domain, tmp_path, 18, ["--operator", "ros2", "--checkpoint", str(STUDENT)])
    rng = random.Random(7)
    modes: list[str] = []
    odom: list[tuple[float, float, float]] = []
    phases = {}

    def pump(until: float) -> None:
        while time.monotonic() < until:
            modes.extend(m.data for m in mode_reader.take(N=10) if isinstance(m, String))
            odom.extend((time.monotonic(), m.pose.pose.position.x, m.pose.pose.position.y)
                        for m in odom_reader.take(N=100) if isinstance(m, Odometry))
            time.sleep(0.01)

    deadline = time.monotonic() + 60
    while "Policy" not in modes and time.monotonic() < deadline and proc.poll() is None:
        pump(time.monotonic() + 0.05)
    assert "Policy" in modes, modes
    # The flood: as fast as Cyclone writes, good twists (a NaN among them) and garbage.
    phases["flood"] = time.monotonic()
    sent = {"flood": 0, "garbage": 0}
    while time.monotonic() < phases["flood"] + 1.5:
        for _ in range(50):
            twist_writer.write(Twist(Vector3(rng.uniform(0.0, 0.2), 0.0, 0.0),
                                     Vector3(0.0, 0.0, 0.0)))
            sent["flood"] += 1
        twist_writer.write(Twist(Vector3(float("nan"), 0.0, 0.0), Vector3(0.0, 0.0, 0.0)))
        for _ in range(10):
            n = rng.randrange(0, 44)  # shorter than a Twist: cannot decode
            garbage_writer.write(Garbage(bytes(rng.randrange(256) for _ in range(n))))
            sent["garbage"] += 1
        pump(time.monotonic() + 0.005)
    # Steady: forward at 0.3 m/s.
    phases["walk"] = time.monotonic()
    while time.monotonic() < phases["walk"] + 4.0:
        twist_writer.write(Twist(Vector3(0.3, 0.0, 0.0), Vector3(0.0, 0.0, 0.0)))
        pump(time.monotonic() + 0.05)
    phases["silence"] = time.monotonic()
    pump(phases["silence"] + 2.0)
    out = finish(proc)
    report = json.loads((tmp_path / "report.json").read_text())
    frames = recording(tmp_path)
    cmd_vel = report["ros2"]["cmd_vel"]
    print(f"sent {sent}; cmd_vel {cmd_vel}; policy {report['policy']['deadline_misses']} "
          f"deadline misses, low-level p99 jitter {report['low_level']['p99_jitter_s'] * 1e6:.0f} us")
    # Garbage was counted and skipped, the NaNs refused, the flood taken.
    assert cmd_vel["malformed"] > 0 and cmd_vel["non_finite"] > 0, cmd_vel
    assert cmd_vel["received"] > 100, cmd_vel
    # Safety as it was: no fault, the modes in their order to the lie-down.
    assert report["low_level"]["faults"] == [], report["low_level"]["faults"]
    assert report["low_level"]["final_mode"] == "LieDown", out
    # (The robot starts damped; it never returns there.)
    assert "Damping" not in modes[modes.index("StandUp"):], modes
    # The command the policy saw: 0.3 m/s forward while the twists came (the recording's own
    # clock: the frames with vx = 0.3 span about the 4 s of the walk), zero after the timeout.
    walking = [f for f in frames if abs(f["cmd"][0] - 0.3) < 1e-5 and abs(f["cmd"][1]) < 1e-6
               and abs(f["cmd"][2]) < 1e-6]
    assert len(walking) >= 0.8 * 50 * 4.0, len(walking)
    t_walk = walking[-1]["t"]
    after = [f for f in frames if f["t"] > t_walk + 0.5 + 0.1]
    assert after and all(f["cmd"] == [0.0, 0.0, 0.0] for f in after), after[:3]
    # The Go1 walked forward: the odometry (the simulator's base pose) during the walk.
    during = [(x, y) for t, x, y in odom if phases["walk"] + 1.0 <= t <= phases["silence"]]
    assert len(during) > 50
    dx = during[-1][0] - during[0][0]
    assert dx > 0.4, (dx, during[0], during[-1])
