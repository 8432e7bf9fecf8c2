"""Shared fixtures: the repository root and the Rust reference binaries."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

# In a loopback-only network namespace (where scripts/test_python.sh runs the Ray tests): Ray
# without token authentication (nothing but this namespace's loopback can reach the cluster)
# and without usage statistics. Ray reads these when it is imported, so before any test module.
if [name for _, name in __import__("socket").if_nameindex()] == ["lo"]:
    os.environ["RAY_AUTH_MODE"] = "disabled"
    os.environ["RAY_USAGE_STATS_ENABLED"] = "0"


def rust_example(name: str) -> Path:
    """The path of a workspace example, built on demand with the workspace's own features
    (the test build's artifacts are reused; `LOCOTOUCH_TARGET_DIR` overrides `target/`)."""
    target = Path(os.environ.get("LOCOTOUCH_TARGET_DIR", ROOT / "target"))
    exe = target / "debug" / "examples" / name
    if not exe.is_file():
        subprocess.run(
            ["cargo", "build", "--quiet", "--workspace", "--example", name],
            cwd=ROOT,
            check=True,
        )
    return exe


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return ROOT


def _free_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="session")
def ray_cluster():
    """A Ray cluster of two nodes on this machine, on the loopback interface alone: a head of
    1 CPU and a worker node of 2 (standing in for two machines), usage statistics and the
    dashboard off. Yields the head's address; the driver is connected to it.

    Ray resolves a node address of 127.0.0.1 to the machine's own address wherever there is
    one, so the cluster runs in a network namespace whose only interface is the loopback
    (`scripts/test_python.sh` runs these tests under `unshare --net`): no packet can go
    anywhere else. Outside one the tests are skipped. Token authentication is off (nothing
    but this machine's loopback can reach the cluster)."""
    ray = pytest.importorskip("ray")
    import socket
    import sys
    import time

    names = [name for _, name in socket.if_nameindex()]
    if names != ["lo"]:
        pytest.skip(
            f"the Ray tests need a loopback-only network namespace (interfaces here: {names}); "
            "scripts/test_python.sh runs them in one"
        )
    port = _free_port()
    env = dict(os.environ)
    cli = [sys.executable, "-m", "ray.scripts.scripts", "start", "--block"]
    common = [
        "--node-ip-address=127.0.0.1",
        "--disable-usage-stats",
        "--object-store-memory=200000000",
    ]
    head = subprocess.Popen(
        cli + ["--head", f"--port={port}", "--include-dashboard=false", "--num-cpus=1"] + common,
        env=env,
    )
    address = f"127.0.0.1:{port}"
    nodes = []
    try:
        node = subprocess.Popen(cli + [f"--address={address}", "--num-cpus=2"] + common, env=env)
        nodes.append(node)
        deadline = time.monotonic() + 120
        while True:
            try:
                ray.init(address=address, _node_ip_address="127.0.0.1", log_to_driver=False)
                break
            except Exception:
                if time.monotonic() > deadline:
                    raise
                time.sleep(1)
        while len([n for n in ray.nodes() if n["Alive"]]) < 2:
            if time.monotonic() > deadline:
                raise RuntimeError("the Ray worker node did not join")
            time.sleep(0.5)
        yield address
    finally:
        if ray.is_initialized():
            ray.shutdown()
        for p in nodes + [head]:
            p.terminate()
        for p in nodes + [head]:
            try:
                p.wait(timeout=60)
            except subprocess.TimeoutExpired:
                p.kill()
