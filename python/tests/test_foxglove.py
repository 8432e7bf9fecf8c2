"""The MCAP recordings and the live Foxglove view, read by independent clients: the `mcap`
package with `mcap-protobuf-support` (each protobuf channel decoded from the schema stored in
the file), and a WebSocket client written here against the published Foxglove protocol
(`foxglove.sdk.v1`), decoding with the schema the server advertises."""

from __future__ import annotations

import base64
import json
import math
import re
import struct
import subprocess
import time
from collections import Counter, defaultdict
from pathlib import Path

import pytest

mcap_reader = pytest.importorskip("mcap.reader")
mcap_protobuf = pytest.importorskip("mcap_protobuf.decoder")
websockets_sync = pytest.importorskip("websockets.sync.client")

from conftest import ROOT, rust_example  # noqa: E402

JOINTS = [f"{leg}_{j}_joint" for leg in ("FR", "FL", "RR", "RL") for j in ("hip", "thigh", "calf")]
PROTOBUF_TOPICS = {
    "/tf": "foxglove.FrameTransforms",
    "/scene": "foxglove.SceneUpdate",
    "/tactile/image": "foxglove.RawImage",
    "/tactile/grid": "foxglove.Grid",
    "/joint_states": "foxglove.JointStates",
    "/joint_targets": "foxglove.JointStates",
    "/events": "foxglove.Log",
}
JSON_TOPICS = [
    "/foot_contacts",
    "/cmd",
    "/base",
    "/supervisor/mode",
    "/timing",
    "/locotouch/header",
    "/locotouch/frame",
]


def sim_go1() -> Path:
    exe = Path(rust_example("deploy")).parent.parent / "sim_go1"
    if not exe.is_file():
        subprocess.run(["cargo", "build", "--quiet", "--workspace", "--bins"], cwd=ROOT, check=True)
    return exe


@pytest.fixture(scope="module")
def deploy_run(tmp_path_factory) -> dict:
    """The deployment on the simulated Go1 (stand up, policy, walk, lie down), recorded as
    JSON Lines and as MCAP in the same run."""
    d = tmp_path_factory.mktemp("deploy")
    jsonl, mcap = d / "run.jsonl", d / "run.mcap"
    out = subprocess.run(
        [str(rust_example("deploy")), "--robot", "sim", "--seconds", "7",
         "--record", str(jsonl), "--record", str(mcap)],
        cwd=ROOT, capture_output=True, text=True, timeout=120, check=True,
    ).stdout
    return {"jsonl": jsonl, "mcap": mcap, "stdout": out}


def read_mcap(path: Path) -> dict:
    """Every message of every channel: protobuf ones decoded by mcap-protobuf-support from
    the file's schemas, JSON ones parsed."""
    out = {"decoded": defaultdict(list), "json": defaultdict(list), "schemas": {}, "times": defaultdict(list)}
    with open(path, "rb") as f:
        reader = mcap_reader.make_reader(f, decoder_factories=[mcap_protobuf.DecoderFactory()])
        summary = reader.get_summary()
        for channel in summary.channels.values():
            schema = summary.schemas[channel.schema_id]
            out["schemas"][channel.topic] = (schema.name, schema.encoding, channel.message_encoding)
        for schema, channel, message, decoded in reader.iter_decoded_messages(
            topics=list(PROTOBUF_TOPICS)
        ):
            out["decoded"][channel.topic].append(decoded)
            out["times"][channel.topic].append(message.log_time)
        for schema, channel, message in reader.iter_messages(topics=JSON_TOPICS):
            out["json"][channel.topic].append(json.loads(message.data))
            out["times"][channel.topic].append(message.log_time)
    return out


def test_every_channel_of_a_deployment_reads_back_with_its_well_known_schema(deploy_run):
    m = read_mcap(deploy_run["mcap"])
    for topic, name in PROTOBUF_TOPICS.items():
        assert m["schemas"][topic] == (name, "protobuf", "protobuf"), topic
        assert m["decoded"][topic], f"no message on {topic}"
    for topic in JSON_TOPICS:
        assert m["schemas"][topic][1:] == ("jsonschema", "json"), topic
        assert m["json"][topic], f"no message on {topic}"
    frames = [json.loads(line) for line in deploy_run["jsonl"].read_text().splitlines()[1:]]
    assert len(frames) > 20
    n = len(frames)
    assert re.search(rf"recorded {n} frames to .*run\.mcap", deploy_run["stdout"])
    # One recording, two containers: the same header and frames.
    header = json.loads(deploy_run["jsonl"].read_text().splitlines()[0])
    assert m["json"]["/locotouch/header"] == [header]
    assert m["json"]["/locotouch/frame"] == frames
    # Log times follow the frames' t (ns since the epoch, one run start).
    t0 = m["times"]["/locotouch/frame"][0] - round(frames[0]["t"] * 1e9)
    frame_ns = [t0 + round(f["t"] * 1e9) for f in frames]
    for topic in ("/joint_targets", "/cmd"):
        assert len(m["times"][topic]) == n, topic  # policy steps only
    # The views' channels also hold the robot outside the policy (standing up, lying down),
    # at the policy thread's 50 Hz: more messages than frames, one at each frame's time.
    at = {}
    for topic in ("/tf", "/tactile/image", "/tactile/grid", "/joint_states", "/foot_contacts",
                  "/timing", "/joint_targets", "/cmd"):
        msgs = m["decoded"][topic] or m["json"][topic]
        by_time = dict(zip(m["times"][topic], msgs))
        missing = [t for t in frame_ns if t not in by_time]
        assert not missing, (topic, len(missing))
        at[topic] = [by_time[t] for t in frame_ns]
    assert len(m["times"]["/tf"]) > n + 100  # 2 s of standing up at 50 Hz at least
    assert m["times"]["/tf"][0] < frame_ns[0]
    for js, jt, f in zip(at["/joint_states"], at["/joint_targets"], frames):
        assert [j.name for j in js.joints] == JOINTS
        assert [j.position for j in js.joints] == f["q"]
        assert [j.velocity for j in js.joints] == f["dq"]
        assert all(math.isfinite(j.effort) for j in js.joints)
        assert [j.position for j in jt.joints] == f["q_target"]
    # Torques: the motors' estimates, not zeros, once the policy drives the joints.
    assert max(abs(j.effort) for js in m["decoded"]["/joint_states"] for j in js.joints) > 1.0
    for img, grid, f in zip(at["/tactile/image"], at["/tactile/grid"], frames):
        assert (img.width, img.height, img.encoding, img.step) == (13, 17, "mono8", 13)
        assert bytes(img.data) == bytes(255 if c == "1" else 0 for c in f["taxels"])
        assert grid.column_count == 13 and grid.fields[0].name == "contact"
        # The grid's data rows run from the back row to the front one.
        rows = [f["taxels"][13 * r: 13 * r + 13] for r in range(17)]
        assert bytes(grid.data) == bytes(int(c) for row in reversed(rows) for c in row)
    for c, f in zip(at["/foot_contacts"], frames):
        assert [c[k] for k in ("FR", "FL", "RR", "RL")] == f["foot_contact"]
    for c, f in zip(at["/cmd"], frames):
        assert [c["vx_m_s"], c["vy_m_s"], c["wz_rad_s"]] == f["cmd"]
    # The transforms: world -> base (the simulator's truth), the legs, the object in the base.
    for tf, f in zip(at["/tf"], frames):
        by_child = {t.child_frame_id: t for t in tf.transforms}
        assert by_child["base"].parent_frame_id == "world"
        assert 0.05 < by_child["base"].translation.z < 0.5
        for leg in ("FR", "FL", "RR", "RL"):
            assert by_child[f"{leg}_thigh"].parent_frame_id == f"{leg}_hip"
            assert by_child[f"{leg}_foot"].parent_frame_id == f"{leg}_calf"
        o = by_child["object"]
        assert o.parent_frame_id == "base"
        got = [o.translation.x, o.translation.y, o.translation.z,
               o.rotation.w, o.rotation.x, o.rotation.y, o.rotation.z]
        assert got == f["object_in_base"]
    # The scene: the trunk, 16 leg links and the cylinder, each locked to its frame.
    scene = m["decoded"]["/scene"][0]
    ids = {e.id: e for e in scene.entities}
    assert len(ids) == 18 and ids["trunk"].frame_id == "base" and ids["trunk"].frame_locked
    assert ids["object"].frame_id == "object" and len(ids["object"].cylinders) == 1
    cyl = ids["object"].cylinders[0]
    assert math.isclose(cyl.size.x / 2, header["object"]["radius"])
    assert math.isclose(cyl.size.z, header["object"]["length"])
    # The supervisor's modes as the deployment printed them, with a log line each.
    printed = re.findall(r"^\s*[\d.]+ s  ([A-Z]\w+)", deploy_run["stdout"], re.M)
    seen = []
    for v in m["json"]["/supervisor/mode"]:
        if not seen or seen[-1] != v["mode"]:
            seen.append(v["mode"])
    assert seen == printed, (printed, seen)
    logs = [e.message for e in m["decoded"]["/events"]]
    for mode in printed:
        assert any(msg.startswith(f"mode {mode}") for msg in logs), (mode, logs)
    # The loops' timing: the policy's compute time and the 500 Hz loop's ticks, increasing.
    timing = m["json"]["/timing"]
    assert all(0 < t["policy_compute_s"] < 0.02 for t in at["/timing"])
    assert sum("policy_compute_s" in t for t in timing) == n
    ticks = [t["loop_ticks"] for t in timing]
    assert ticks == sorted(ticks) and ticks[-1] > ticks[0]
    assert all(0.0 < t["loop_period_s"] < 0.05 for t in timing)


def test_the_discrepancy_workflow_reads_the_mcap_as_it_reads_the_json_lines(deploy_run, tmp_path):
    """`sim_gap` on the two containers of one run: the same frames, the same report."""
    reports = []
    for src in ("jsonl", "mcap"):
        (tmp_path / src).mkdir()
        out = subprocess.run(
            [str(rust_example("sim_gap")), "--measured", str(deploy_run[src]),
             "--report", str(tmp_path / src / "report.json")],
            cwd=ROOT, capture_output=True, text=True, timeout=600,
        )
        assert out.returncode == 0, out.stderr
        reports.append(json.loads((tmp_path / src / "report.json").read_text()))
    assert reports[0] == reports[1]


def _advertised(ws) -> dict:
    channels = {}
    deadline = time.time() + 10
    while time.time() < deadline and len(channels) < 14:
        msg = ws.recv(timeout=5)
        if isinstance(msg, str):
            v = json.loads(msg)
            if v.get("op") == "advertise":
                for c in v["channels"]:
                    channels[c["topic"]] = c
    return channels


def _message_class(channel: dict):
    """A protobuf class built from the FileDescriptorSet the server advertised."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    fds = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(channel["schema"]))
    pool = descriptor_pool.DescriptorPool()
    for fd in fds.file:
        pool.Add(fd)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(channel["schemaName"]))


def test_a_live_viewer_subscribes_and_receives_the_channels_at_the_stated_rate():
    proc = subprocess.Popen(
        [str(sim_go1()), "--addr", "127.0.0.1:0", "--foxglove", "0", "--duration-s", "12"],
        cwd=ROOT, stdout=subprocess.PIPE, text=True,
    )
    try:
        port = None
        for _ in range(5):
            line = proc.stdout.readline()
            if (hit := re.search(r"live view: ws://127\.0\.0\.1:(\d+)", line)):
                port = int(hit.group(1))
                break
        assert port, "no live view line"
        with websockets_sync.connect(
            f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"], open_timeout=10
        ) as ws:
            assert ws.subprotocol == "foxglove.sdk.v1"
            channels = _advertised(ws)
            assert set(PROTOBUF_TOPICS) | set(JSON_TOPICS) <= set(channels), sorted(channels)
            subs = {k + 1: c for k, c in enumerate(channels.values())}
            ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                {"id": sid, "channelId": c["id"]} for sid, c in subs.items()]}))
            classes = {sid: _message_class(c) for sid, c in subs.items() if c["encoding"] == "protobuf"}
            counts, first, last, tf = Counter(), {}, {}, None
            start = time.time()
            while time.time() - start < 4.0:
                msg = ws.recv(timeout=5)
                if isinstance(msg, str):
                    continue
                op, sid, t_ns = struct.unpack_from("<BIQ", msg)
                assert op == 1
                topic = subs[sid]["topic"]
                payload = msg[13:]
                if sid in classes:
                    decoded = classes[sid].FromString(payload)
                    if topic == "/tf":
                        tf = decoded
                else:
                    decoded = json.loads(payload)
                counts[topic] += 1
                first.setdefault(topic, t_ns)
                last[topic] = t_ns
    finally:
        proc.terminate()
        proc.wait(timeout=20)
    # 25 samples a second of the 50 Hz frames (message times are the run's, so the rate is
    # measured on them: the viewer's own clock adds the machine's scheduling).
    for topic in ("/tf", "/joint_states", "/tactile/image", "/locotouch/frame"):
        span_s = (last[topic] - first[topic]) * 1e-9
        rate = (counts[topic] - 1) / span_s
        assert 20.0 < rate < 26.0, (topic, rate, counts[topic])
    assert counts["/scene"] >= 2 and counts["/locotouch/header"] >= 2
    by_child = {t.child_frame_id: t for t in tf.transforms}
    assert by_child["base"].parent_frame_id == "world" and 0.0 < by_child["base"].translation.z < 0.5
