"""The student's DAgger on Ray against the in-process trainer: collection throughput.

    unshare --net --map-root-user python3 scripts/loopback_netns.py \
        python3 python/bench/dagger_scaling.py <distill binary> [envs_per_worker] [workers ...]

(in a loopback-only network namespace: the Ray node then listens on 127.0.0.1 alone).

For each worker count (default 1 and 2), BC then one DAgger iteration (`envs_per_worker`
worlds a worker, default 64, 10 s episodes; 2 * 16,000 completed steps per iteration and
worker, one pass over the buffer) as a `DistributedDagger` run (one thread a worker, the
learner on as many threads as there are workers) and in process (`examples/distill.rs`, the
same recipe on `workers * envs_per_worker` worlds and as many threads). Prints the
environment steps per second of the collection (teacher and student acting, every step
labelled), of the DAgger iteration alone (the student acting), the seconds of the training
pass, and the transport's share of the collection (dispatch, the object store, the episodes
unpacked: the driver's collection time minus the slowest worker's). Both sides must come from
the same build, which is the caller's care.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from locotouch import _locotouch as native
from locotouch.distributed import DistributedDagger, distill_recipe

ROOT = Path(__file__).resolve().parents[2]
TEACHER = ROOT / "models" / "teacher_warm"
STEPS = 16_000


def rates(logs: list[dict]) -> dict:
    """Collection steps/s over both iterations, the DAgger iteration's, training s."""
    steps = [logs[0]["total_steps"]] + [
        b["total_steps"] - a["total_steps"] for a, b in zip(logs, logs[1:])
    ]
    figs = [dict(l["figures"]) for l in logs]
    collect = [f["collect_s"] for f in figs]
    return {
        "collect_steps_per_s": sum(steps) / sum(collect),
        "dagger_steps_per_s": steps[1] / collect[1],
        "train_s": sum(f["train_s"] for f in figs),
        "transport_s": sum(f.get("time/transport_s", 0.0) for f in figs),
        "collect_s": sum(collect),
    }


def main() -> None:
    import ray

    exe = sys.argv[1]
    envs = int(sys.argv[2]) if len(sys.argv) > 2 else 64
    counts = [int(a) for a in sys.argv[3:]] or [1, 2]
    ray.init(
        address="local",
        _node_ip_address="127.0.0.1",
        include_dashboard=False,
        num_cpus=max(counts) + 1,
        log_to_driver=False,
    )
    with tempfile.TemporaryDirectory() as tmp:
        for n in counts:
            per_iteration = 2 * STEPS * n
            dagger = {
                "bc_steps": per_iteration,
                "dagger_iterations": 1,
                "steps_per_iteration": per_iteration,
                "bc_epochs": 1,
                "epochs_base": 1,
                "epochs_per_iteration": 0,
            }
            rust = Path(tmp) / f"rust_{n}"
            subprocess.run(
                [exe, "--teacher", str(TEACHER), "--out", str(rust), "--envs", str(envs * n),
                 "--bc-steps", str(per_iteration), "--dagger-iterations", "1",
                 "--steps-per-iteration", str(per_iteration), "--bc-epochs", "1",
                 "--epochs-base", "1", "--threads", str(n)],
                check=True, capture_output=True,
            )
            ours = rates(native.read_training_logs(str(rust / "training.csv")))
            recipe = distill_recipe(TEACHER, distill_env={"envs": envs}, dagger=dagger)
            run = DistributedDagger(
                recipe, Path(tmp) / f"ray_{n}", num_workers=n, learner_threads=n
            )
            theirs = rates(run.train())
            run.close()
            print(json.dumps({"workers": n, "worlds": envs * n, "ray": theirs, "in_process": ours}),
                  flush=True)
            print(
                f"{n} worker(s), {envs * n} worlds: collection {theirs['collect_steps_per_s']:,.0f} "
                f"steps/s on Ray vs {ours['collect_steps_per_s']:,.0f} in process "
                f"(ratio {theirs['collect_steps_per_s'] / ours['collect_steps_per_s']:.2f}); DAgger "
                f"iteration {theirs['dagger_steps_per_s']:,.0f} vs {ours['dagger_steps_per_s']:,.0f}; "
                f"transport {100 * theirs['transport_s'] / theirs['collect_s']:.1f} % of the "
                f"collection; training {theirs['train_s']:.1f} s vs {ours['train_s']:.1f} s",
                flush=True,
            )


if __name__ == "__main__":
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    main()
