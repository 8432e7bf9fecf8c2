"""The Python API's overhead per step against the Rust API, side by side in one run.

    python python/bench/overhead.py <env_throughput binary> [envs] [steps] [threads] [rounds]

Interleaves rounds of `locotouch-env`'s `env_throughput` example (the Rust API: `BatchEnv::step`
into its own buffers, zero actions, the teacher's task) and the same loop through
`locotouch.VectorEnv.step` (the same worlds, actions and threads), and prints each round's
control steps per second, the medians and the overhead `1 - python / rust`. Both sides must
come from the same build (the same Cargo profile and rapier), which is the caller's care.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import time

import numpy as np

import locotouch


def rust_round(exe: str, n: int, steps: int, threads: int) -> float:
    out = subprocess.run(
        [exe, str(n), str(steps), str(threads), "teacher", "standing"],
        check=True, capture_output=True, text=True,
    ).stdout
    line = [l for l in out.splitlines() if l.startswith("control_steps_per_s")][-1]
    return float(line.split()[1])


def python_round(n: int, steps: int, threads: int) -> float:
    env = locotouch.VectorEnv(n, preset="teacher", seed=0, num_threads=threads)
    env.reset()
    actions = np.zeros((n, 12), np.float32)
    env.step(actions)  # warm-up, as the Rust example
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step(actions)
    el = time.perf_counter() - t0
    env.close()
    return n * steps / el


def wrapper_cost_us(steps: int = 2000) -> tuple[float, float]:
    """The Python layer's own cost per step, in microseconds: `VectorEnv.step` against the
    native `step` it wraps, on one world (where the physics is smallest), interleaved."""
    env = locotouch.VectorEnv(1, preset="teacher", seed=0, num_threads=1)
    native = env.native
    actions = np.zeros((1, 12), np.float32)
    full, bare = [], []
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(steps):
            env.step(actions)
        full.append((time.perf_counter() - t0) / steps)
        t0 = time.perf_counter()
        for _ in range(steps):
            native.step(actions)
        bare.append((time.perf_counter() - t0) / steps)
    return 1e6 * statistics.median(full), 1e6 * statistics.median(bare)


def main() -> None:
    exe = sys.argv[1]
    args = [int(a) for a in sys.argv[2:]]
    n, steps, threads, rounds = (args + [256, 100, 2, 3][len(args) :])[:4]
    rust, py = [], []
    for r in range(rounds):
        rust.append(rust_round(exe, n, steps, threads))
        py.append(python_round(n, steps, threads))
        print(f"round {r + 1}: rust {rust[-1]:.0f} control steps/s, python {py[-1]:.0f}", flush=True)
    mr, mp = statistics.median(rust), statistics.median(py)
    print(f"median: rust {mr:.0f}, python {mp:.0f} control steps/s; python / rust {mp / mr:.3f}")
    print(f"overhead {100 * (1 - mp / mr):.1f} %  ({n} worlds, {steps} steps, {threads} threads, rapier {locotouch.RAPIER_BUILD})")
    full, bare = wrapper_cost_us()
    step_us = 1e6 * n / mr
    print(
        f"one world: VectorEnv.step {full:.1f} us, the native step {bare:.1f} us: the Python layer "
        f"costs {full - bare:.1f} us a step, {100 * (full - bare) / step_us:.2f} % of a {n}-world step ({step_us / 1000:.1f} ms)"
    )


if __name__ == "__main__":
    main()
