"""Our PPO on Ray against the in-process trainer, side by side in one run.

    unshare --net --map-root-user python3 scripts/loopback_netns.py \
        python3 python/bench/distributed_scaling.py <train binary> [envs_per_worker] \
        [iterations] [workers ...]

(in a loopback-only network namespace: Ray's node then listens on 127.0.0.1 alone).

For each worker count (default 1, 2 and the machine's CPU count), a `DistributedPpo` run of
the teacher's recipe (`envs_per_worker` worlds a worker, 24 steps a world, one thread a
worker, the learner on as many threads as there are workers: they wait while it updates) on a local Ray cluster on 127.0.0.1, interleaved with the
in-process trainer (`examples/train.rs`, the same recipe and worlds a worker, as many threads
as the distributed run has workers). Prints, per run, samples per second (the iterations but
the first), the seconds of an iteration in collection (the slowest worker's), in the update
and in transport (dispatch, the object store, waiting for the slowest worker), and the cost
per sample against the in-process trainer on the same number of cores. Both sides must come
from the same build, which is the caller's care.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from locotouch import _locotouch as native
from locotouch.distributed import DistributedPpo, ppo_recipe


STEPS = 24  # a world's steps an iteration (the recipe's default)


def in_process(exe: str, envs: int, iterations: int, threads: int, out: Path) -> dict:
    subprocess.run(
        [exe, "--task", "teacher", "--envs", str(envs), "--iterations", str(iterations),
         "--threads", str(threads), "--seed", "0", "--out", str(out)],
        check=True, capture_output=True,
    )
    logs = native.read_training_logs(str(out / "training.csv"))[1:]
    return summary(logs, envs * STEPS)


def summary(logs: list[dict], per_iteration: int) -> dict:
    """Samples per second and the mean seconds of an iteration's parts (first one left out)."""
    seconds = sum(per_iteration / l["steps_per_s"] for l in logs)

    def mean(name: str) -> float:
        return float(np.mean([dict(l["figures"]).get(name, np.nan) for l in logs]))

    return {
        "samples_per_s": per_iteration * len(logs) / seconds,
        "iteration_s": seconds / len(logs),
        "collect_s": mean("time/collect_s"),
        "env_s": mean("time/env_s"),
        "update_s": mean("time/update_s"),
        "transport_s": mean("time/transport_s"),
    }


def distributed(workers: int, envs: int, iterations: int, out: Path) -> dict:
    recipe = ppo_recipe("teacher", train_env={"envs": envs, "seed": 0})
    # The workers wait while the learner updates: it takes their cores (as in-process).
    run = DistributedPpo(
        recipe, out, num_workers=workers, learner_threads=workers, save_every=0
    )
    logs = run.train(iterations)[1:]
    run.close()
    return summary(logs, workers * envs * STEPS)


def main() -> None:
    import ray

    exe = sys.argv[1]
    envs = int(sys.argv[2]) if len(sys.argv) > 2 else 256
    iterations = int(sys.argv[3]) if len(sys.argv) > 3 else 6
    counts = [int(a) for a in sys.argv[4:]] or sorted({1, 2, os.cpu_count() or 2})
    ray.init(
        address="local",  # a cluster of its own, not a running one
        _node_ip_address="127.0.0.1",
        include_dashboard=False,
        num_cpus=max(counts) + 1,
        log_to_driver=False,
    )
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for w in counts:
            rust = in_process(exe, envs * w, iterations, w, Path(tmp) / f"rust{w}")
            ours = distributed(w, envs, iterations, Path(tmp) / f"ray{w}")
            rows.append((w, rust, ours))
            print(json.dumps({"workers": w, "in_process": rust, "ray": ours}), flush=True)
    base = rows[0][2]["samples_per_s"]
    print()
    print("| workers | worlds | Ray samples/s | scaling | in-process samples/s (same cores) "
          "| Ray cost per sample / in-process | collect s | update s | transport s (share) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for w, rust, ours in rows:
        it = ours["iteration_s"]
        print(
            f"| {w} | {w * envs} | {ours['samples_per_s']:,.0f} | "
            f"{ours['samples_per_s'] / base:.2f} | {rust['samples_per_s']:,.0f} | "
            f"{rust['samples_per_s'] / ours['samples_per_s']:.2f} | {ours['collect_s']:.2f} | "
            f"{ours['update_s']:.2f} | {ours['transport_s']:.2f} "
            f"({100 * ours['transport_s'] / it:.0f} %) |"
        )


if __name__ == "__main__":
    main()
