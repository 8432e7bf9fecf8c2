"""The Python environment runs the very same trajectory as the Rust API, bit for bit."""

from __future__ import annotations

import json
import subprocess

import numpy as np
from conftest import rust_example
from test_vector_env import scripted

import locotouch


def test_the_same_seed_and_actions_give_the_rust_apis_trajectory(tmp_path):
    n, seed, steps = 3, 42, 30
    config = locotouch.resolve_config("student")  # every group on: actor, critic, tactile
    path = tmp_path / "config.json"
    path.write_text(json.dumps(config))
    exe = rust_example("rollout_trace")
    text = subprocess.run(
        [str(exe), str(path), str(n), str(seed), str(steps)],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    lines = [json.loads(line) for line in text.splitlines()]
    assert len(lines) == steps + 1

    env = locotouch.VectorEnv(n, preset="student", seed=seed)
    obs = {k: v.copy() for k, v in env._obs.items()}  # the first observation, as built
    for k, line in enumerate(lines):
        if k > 0:
            obs, r, te, tr, _ = env.step(scripted(k, n))
            np.testing.assert_array_equal(r, np.array(line["reward"], np.float32))
            np.testing.assert_array_equal(te, line["terminated"])
            np.testing.assert_array_equal(tr, line["truncated"])
        for group in ("actor", "critic", "tactile"):
            want = np.array(line[group], np.float32).reshape(n, -1)
            got = obs[group].reshape(n, -1)
            np.testing.assert_array_equal(got, want, err_msg=f"step {k}, {group}")
