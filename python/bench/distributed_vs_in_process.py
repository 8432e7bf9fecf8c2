"""Does our PPO on Ray learn as the in-process trainer does? The same recipe, several seeds.

    unshare --net --map-root-user python3 scripts/loopback_netns.py \
        python3 python/bench/distributed_vs_in_process.py <train binary> [iterations] \
        [workers] [seeds ...]

(in a loopback-only network namespace: the Ray node then listens on 127.0.0.1 alone).

For each seed, the teacher's recipe (256 worlds, 24 steps a world, the CPU networks) trained
for `iterations` iterations twice: in-process (`examples/train.rs --envs 256`, 2 threads) and
as a `DistributedPpo` run of `workers` workers of `256 / workers` worlds each (one thread a
worker, the learner on 2): the same batch of 256 worlds a step, drawn from other streams, and
each worker's command curriculum advancing on its own episodes. Prints each run's mean
episode return and length over its last 10 iterations, then the two sides' means across the
seeds, their difference and Welch's t (|t| < 2: no difference the seeds can tell). Both
sides must come from the same build, which is the caller's care. Writes the runs' logs under
`LOCOTOUCH_BENCH_DIR` (default: a temporary directory).
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from locotouch import _locotouch as native
from locotouch.distributed import DistributedPpo, ppo_recipe

ENVS = 256
LAST = 10


def tail_means(logs: list[dict]) -> tuple[float, float]:
    figs = [dict(l["figures"]) for l in logs[-LAST:]]
    return (
        float(np.mean([f["mean_return"] for f in figs])),
        float(np.mean([f["mean_episode_length"] for f in figs])),
    )


def welch(a: list[float], b: list[float]) -> float:
    va, vb = np.var(a, ddof=1), np.var(b, ddof=1)
    se = math.sqrt(va / len(a) + vb / len(b))
    return float((np.mean(a) - np.mean(b)) / se) if se > 0 else math.nan


def main() -> None:
    import ray

    exe = sys.argv[1]
    iterations = int(sys.argv[2]) if len(sys.argv) > 2 else 80
    workers = int(sys.argv[3]) if len(sys.argv) > 3 else 2
    seeds = [int(s) for s in sys.argv[4:]] or [1, 2, 3]
    root = Path(os.environ.get("LOCOTOUCH_BENCH_DIR") or tempfile.mkdtemp())
    ray.init(
        address="local",  # a cluster of its own, not a running one
        _node_ip_address="127.0.0.1",
        include_dashboard=False,
        num_cpus=max(workers, 2),
        log_to_driver=False,
    )
    rows = []
    for seed in seeds:
        out = root / f"in_process_{seed}"
        subprocess.run(
            [exe, "--task", "teacher", "--envs", str(ENVS), "--iterations", str(iterations),
             "--threads", "2", "--seed", str(seed), "--out", str(out)],
            check=True, capture_output=True,
        )
        ours = tail_means(native.read_training_logs(str(out / "training.csv")))
        recipe = ppo_recipe(
            "teacher", train_env={"envs": ENVS, "seed": seed}, policy={"seed": seed}
        )
        run = DistributedPpo(
            recipe, root / f"ray_{seed}", num_workers=workers,
            envs_per_worker=ENVS // workers, learner_threads=2, save_every=0,
        )
        logs = run.train(iterations)
        run.close()
        theirs = tail_means(logs)
        rows.append((seed, ours, theirs))
        print(
            f"seed {seed}: in-process return {ours[0]:.2f}, episode {ours[1]:.0f} steps; "
            f"Ray x{workers} return {theirs[0]:.2f}, episode {theirs[1]:.0f} steps",
            flush=True,
        )
    for k, name in enumerate(("return", "episode length")):
        a = [r[1][k] for r in rows]
        b = [r[2][k] for r in rows]
        print(
            f"{name} over the last {LAST} of {iterations} iterations, {len(seeds)} seeds: "
            f"in-process {np.mean(a):.2f} +- {np.std(a, ddof=1):.2f}, Ray x{workers} "
            f"{np.mean(b):.2f} +- {np.std(b, ddof=1):.2f}; difference {np.mean(b) - np.mean(a):+.2f}, "
            f"Welch t {welch(b, a):+.2f}"
        )
    print(f"logs under {root}")


if __name__ == "__main__":
    main()
