"""The 500 Hz loop's jitter with each of the toolchain's interfaces off and on.

Runs the deployment on the simulated Go1 (`deploy --robot sim`, the scripted stand-up, policy,
walk and lie-down) several times in each configuration, interleaved, and prints the low-level
loop's and the policy loop's timing from each run's report:

- `off`: no recorder, no live view;
- `jsonl`: the recording format (JSON Lines);
- `mcap`: the recording as MCAP (and JSON Lines);
- `live, no viewer`: the Foxglove WebSocket server running, nobody connected;
- `live + viewer`: a client (written here against the protocol) subscribed to every channel,
  reading as fast as it can.

    python3 python/bench/foxglove_jitter.py target/release/examples/deploy [runs] [seconds]
"""

from __future__ import annotations

import json
import re
import statistics
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

from websockets.sync.client import connect


def viewer(port: int, stop: threading.Event, counts: dict) -> None:
    with connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"], open_timeout=10) as ws:
        subscribed = False
        n = 0
        while not stop.is_set():
            try:
                msg = ws.recv(timeout=0.5)
            except TimeoutError:
                continue
            except Exception:
                break
            if isinstance(msg, str):
                v = json.loads(msg)
                if v.get("op") == "advertise" and not subscribed:
                    ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                        {"id": c["id"], "channelId": c["id"]} for c in v["channels"]]}))
                    subscribed = True
            else:
                n += 1
        counts["messages"] = n


def run(deploy: str, mode: str, seconds: float, tmp: Path) -> dict:
    args = [deploy, "--robot", "sim", "--seconds", str(seconds), "--report", str(tmp / "r.json")]
    for f in tmp.glob("run.*"):
        f.unlink()
    if mode in ("jsonl", "mcap"):
        args += ["--record", str(tmp / "run.jsonl")]
    if mode == "mcap":
        args += ["--record", str(tmp / "run.mcap")]
    if mode.startswith("live"):
        args += ["--foxglove", "0"]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, text=True)
    stop, counts, thread = threading.Event(), {}, None
    out = []
    for line in proc.stdout:
        out.append(line)
        hit = re.search(r"live view: ws://127\.0\.0\.1:(\d+)", line)
        if hit and mode == "live + viewer":
            thread = threading.Thread(target=viewer, args=(int(hit.group(1)), stop, counts))
            thread.start()
    proc.wait()
    stop.set()
    if thread:
        thread.join()
    r = json.loads((tmp / "r.json").read_text())
    low, pol = r["low_level"], r["policy"]
    return {
        "p50_us": low["p50_jitter_s"] * 1e6,
        "p99_us": low["p99_jitter_s"] * 1e6,
        "max_ms": low["max_jitter_s"] * 1e3,
        "overruns": low["overruns"],
        "policy_p99_us": pol["p99_jitter_s"] * 1e6,
        "policy_misses": pol["deadline_misses"],
        "viewer_messages": counts.get("messages", 0),
    }


def main() -> None:
    deploy = sys.argv[1]
    runs = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    seconds = float(sys.argv[3]) if len(sys.argv) > 3 else 8.0
    modes = ["off", "jsonl", "mcap", "live, no viewer", "live + viewer"]
    results = {m: [] for m in modes}
    with tempfile.TemporaryDirectory() as d:
        for _ in range(runs):
            for m in modes:
                results[m].append(run(deploy, m, seconds, Path(d)))
    print(f"{runs} runs of {seconds:.0f} s each, interleaved; medians over runs")
    print("| interface | 500 Hz p50 jitter us | p99 us | max ms | overruns | 50 Hz p99 us | "
          "policy deadline misses | viewer messages |")
    print("|---|---|---|---|---|---|---|---|")
    for m in modes:
        rs = results[m]
        med = {k: statistics.median(r[k] for r in rs) for k in rs[0]}
        print(f"| {m} | {med['p50_us']:.0f} | {med['p99_us']:.0f} | {med['max_ms']:.1f} | "
              f"{med['overruns']:.0f} | {med['policy_p99_us']:.0f} | {med['policy_misses']:.0f} | "
              f"{med['viewer_messages']:.0f} |")


if __name__ == "__main__":
    main()
