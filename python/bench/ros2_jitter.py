"""The 500 Hz loop's and the policy loop's timing with the ROS 2 bridge off and on.

Runs the deployment on the simulated Go1 (`deploy --robot sim`, the scripted stand-up, policy,
walk and lie-down) several times in each configuration, interleaved, in a network namespace of
its own (loopback only), and prints each configuration's timing from the runs' reports:

- `off`: no bridge;
- `bridge, no subscriber`: `--ros2 --ros2-loopback`, nobody listening;
- `bridge + subscriber`: a Cyclone DDS participant subscribed to every topic, reading all;
- `bridge + subscriber + cmd_vel flood`: the same, and `--operator ros2:script` with Cyclone
  writing twists and undecodable payloads on cmd_vel as fast as it can for the whole run.

    unshare --net --map-root-user python3 scripts/loopback_netns.py \\
        python3 python/bench/ros2_jitter.py target/release/examples/deploy [runs] [seconds]
"""

from __future__ import annotations

import json
import random
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from ros2_idl import (  # noqa: E402
    Garbage, Image, Imu, JointState, Odometry, String, Twist, UInt8MultiArray, Vector3,
    use_loopback,
)

use_loopback()
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.qos import Policy, Qos  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402

TOPICS = {"rt/joint_states": JointState, "rt/imu/data": Imu, "rt/tactile/image": Image,
          "rt/foot_contacts": UInt8MultiArray, "rt/odom": Odometry, "rt/supervisor/mode": String}
MODES = ["off", "bridge, no subscriber", "bridge + subscriber", "bridge + subscriber + cmd_vel flood"]


def subscriber(dp, stop: threading.Event, counts: dict) -> None:
    qos = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(100))
    readers = [DataReader(dp, Topic(dp, name, ty), qos=qos) for name, ty in TOPICS.items()]
    n = 0
    while not stop.is_set():
        for r in readers:
            n += len(r.take(N=100))
        time.sleep(0.002)
    counts["received"] = n


def flood(dp, domain: int, stop: threading.Event, counts: dict) -> None:
    rng = random.Random(1)
    xcdr1 = Qos(Policy.Reliability.BestEffort, Policy.DataRepresentation(use_cdrv0_representation=True))
    twists = DataWriter(dp, Topic(dp, "rt/cmd_vel", Twist), qos=xcdr1)
    dp2 = DomainParticipant(domain)  # another participant: Garbage shares Twist's type name
    garbage = DataWriter(dp2, Topic(dp2, "rt/cmd_vel", Garbage), qos=xcdr1)
    n = 0
    while not stop.is_set():
        for _ in range(20):
            twists.write(Twist(Vector3(rng.uniform(-0.2, 0.2), 0.0, 0.0), Vector3(0.0, 0.0, 0.0)))
            garbage.write(Garbage(bytes(rng.randrange(256) for _ in range(rng.randrange(44)))))
            n += 2
        time.sleep(0.001)
    counts["sent"] = n


def run(deploy: str, mode: str, seconds: float, tmp: Path, domain: int) -> dict:
    args = [deploy, "--robot", "sim", "--seconds", str(seconds), "--report", str(tmp / "r.json")]
    if mode != "off":
        args += ["--ros2", "--ros2-loopback", "--ros2-domain", str(domain)]
    if "flood" in mode:
        args += ["--operator", "ros2:script"]
    stop, counts, threads = threading.Event(), {}, []
    if mode.startswith("bridge +"):
        dp = DomainParticipant(domain)
        threads.append(threading.Thread(target=subscriber, args=(dp, stop, counts)))
        if "flood" in mode:
            threads.append(threading.Thread(target=flood, args=(dp, domain, stop, counts)))
    for t in threads:
        t.start()
    subprocess.run(args, stdout=subprocess.DEVNULL, check=True)
    stop.set()
    for t in threads:
        t.join()
    r = json.loads((tmp / "r.json").read_text())
    low, pol = r["low_level"], r["policy"]
    return {
        "p50_us": low["p50_jitter_s"] * 1e6, "p99_us": low["p99_jitter_s"] * 1e6,
        "max_ms": low["max_jitter_s"] * 1e3, "overruns": low["overruns"],
        "policy_max_ms": pol["max_jitter_s"] * 1e3, "misses": pol["deadline_misses"],
        "faults": len(low["faults"]), "received": counts.get("received", 0),
        "sent": counts.get("sent", 0), "ros2": r.get("ros2"),
    }


def main() -> None:
    deploy = sys.argv[1]
    runs = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    seconds = float(sys.argv[3]) if len(sys.argv) > 3 else 8.0
    results = {m: [] for m in MODES}
    with tempfile.TemporaryDirectory() as d:
        for k in range(runs):
            for i, mode in enumerate(MODES):
                results[mode].append(run(deploy, mode, seconds, Path(d), 30 + i))
                print(mode, results[mode][-1], flush=True)
    print(f"\n{runs} runs of {seconds} s each; medians over runs")
    print("| configuration | low-level p50 jitter | p99 | max | overruns | policy max jitter "
          "| policy deadline misses | faults | DDS samples |")
    print("|---|---|---|---|---|---|---|---|---|")
    for mode, rs in results.items():
        med = lambda key: statistics.median(r[key] for r in rs)  # noqa: E731
        traffic = f"{med('received'):.0f} received" if mode.startswith("bridge +") else "-"
        if "flood" in mode:
            traffic += f", {med('sent'):.0f} sent on cmd_vel"
        print(f"| {mode} | {med('p50_us'):.0f} us | {med('p99_us'):.0f} us | {med('max_ms'):.1f} ms "
              f"| {med('overruns'):.0f} | {med('policy_max_ms'):.1f} ms | {sum(r['misses'] for r in rs)} "
              f"| {sum(r['faults'] for r in rs)} | {traffic} |")


if __name__ == "__main__":
    main()
