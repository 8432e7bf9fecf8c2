"""Train our environment with RLlib's PPO (Ray's learner, its new API stack), then evaluate the
result with the paper's protocol in Rust.

    python -m venv --system-site-packages .venv-rllib    # RLlib pins gymnasium 1.2.2
    .venv-rllib/bin/pip install "./python[rllib]"        # + PyTorch and safetensors
    .venv-rllib/bin/python python/examples/train_rllib.py --task teacher --envs 64 \
        --budget-minutes 10 --out runs/rllib_teacher

RLlib steps single-robot environments (`locotouch.TransportEnv`, one world each) in its own
`gymnasium` vector env: its env runners assume Gymnasium's next-step autoreset (the step after
an episode's end returns the next episode's first observation), while `locotouch.VectorEnv`
resets in the same step (and hands the final observation in `info`), so the batched env is
not given to RLlib. The policy and the value function both read the actor's observation
group (RLlib's PPO has no asymmetric critic); the hyper-parameters are our recipe's (24 steps
a world, 5 epochs of 4 mini-batches, learning rate 1e-3, gamma 0.99, lambda 0.95, clip 0.2,
entropy 0.01, ELU networks 256-128-64 with a state-independent log std; RLlib's KL penalty
instead of our adaptive learning rate). At the end the policy is written as one of our
checkpoints (`config.json` + `ppo_last.safetensors` in `--out/ours`): `locotouch.load_policy`
reads it and its `evaluate` runs the paper's B/T success protocol on it.

Ray starts a local cluster of its own (`address="local"`, node address 127.0.0.1, usage
statistics off); run it inside `unshare --net --map-root-user python3
scripts/loopback_netns.py ...` to keep every packet on the loopback interface.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")

import gymnasium
import numpy as np

import locotouch
from locotouch import _locotouch as native


class ActorObservation(gymnasium.ObservationWrapper):
    """One robot's environment with its actor group alone as the observation (a flat Box)."""

    def __init__(self, env: locotouch.TransportEnv) -> None:
        super().__init__(env)
        self.observation_space = env.observation_space["actor"]

    def observation(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        return observation["actor"]


def make_env(context: Any) -> gymnasium.Env:
    """RLlib's env creator: `context` holds `preset`, `config` (our env config) and `seed`."""
    seed = int(context.get("seed", 0)) + 1000 * int(getattr(context, "worker_index", 0))
    env = locotouch.TransportEnv(
        context.get("preset", "teacher"), config=context.get("config"), seed=seed, num_threads=1
    )
    return ActorObservation(env)


def ppo_config(recipe: dict, args: argparse.Namespace) -> Any:
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig

    ppo, policy = recipe["ppo"], recipe["policy"]
    batch = args.envs * ppo["steps_per_env"]
    return (
        PPOConfig()
        .environment(
            "locotouch-actor",
            env_config={"preset": args.task, "config": recipe["env"], "seed": args.seed},
        )
        .env_runners(
            num_env_runners=args.env_runners,
            num_envs_per_env_runner=args.envs // max(args.env_runners, 1),
            rollout_fragment_length=ppo["steps_per_env"],
            gym_env_vectorize_mode="sync",
        )
        # Our actions are joint-position offsets the environment clips itself (as the Rust
        # trainer sends them): not squashed to [-1, 1] and rescaled.
        .environment(normalize_actions=False, clip_actions=True)
        .training(
            train_batch_size_per_learner=batch,
            minibatch_size=batch // ppo["minibatches"],
            num_epochs=ppo["epochs"],
            lr=ppo["learning_rate"],
            gamma=ppo["gamma"],
            lambda_=ppo["lambda"],
            clip_param=ppo["clip"],
            entropy_coeff=ppo["entropy_coef"],
            vf_loss_coeff=ppo["value_coef"],
            grad_clip=ppo["max_grad_norm"],
            kl_target=ppo["schedule"]["adaptive"]["kl_target"],
        )
        .rl_module(
            model_config=DefaultModelConfig(
                fcnet_hiddens=list(policy["actor_hidden"]),
                fcnet_activation="elu",
                free_log_std=True,
                vf_share_layers=False,
            )
        )
        .learners(num_learners=0)
        .debugging(seed=args.seed)
    )


def linear_layers(state: dict[str, np.ndarray], *prefixes: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """The (weight, bias) pairs of the linear layers under `prefixes`, in order (the prefixes'
    order, then the layer index in the name)."""
    out = []
    for prefix in prefixes:
        names = sorted(
            (k for k in state if k.startswith(prefix) and k.endswith(".weight")),
            key=lambda k: [int(t) if t.isdigit() else t for t in k.split(".")],
        )
        out += [(state[k], state[k[: -len("weight")] + "bias"]) for k in names]
    return out


def export(algo: Any, recipe: dict, out: Path) -> None:
    """The trained policy as our actor-critic checkpoint: the actor's encoder and head as
    `actor.<2i>.weight` ..., the value function's as `critic.*` (it read the actor's group:
    the exported recipe's critic width is the actor's), `log_std`."""
    state = {
        k: np.asarray(v) for k, v in algo.learner_group.get_weights()["default_policy"].items()
    }
    actor = linear_layers(state, "encoder.actor_encoder.", "pi.")
    critic = linear_layers(state, "encoder.critic_encoder.", "vf.")
    hidden = len(recipe["policy"]["actor_hidden"])
    log_std = [k for k in state if k.endswith(".log_std")]
    if len(actor) != hidden + 1 or len(critic) != hidden + 1 or len(log_std) != 1:
        raise RuntimeError(
            f"unexpected RLlib module layout: {sorted(state)} (RLlib's default PPO module "
            "with vf_share_layers=False and free_log_std=True expected)"
        )
    tensors: dict[str, np.ndarray] = {}
    for prefix, net in (("actor", actor), ("critic", critic)):
        for i, (w, b) in enumerate(net):
            tensors[f"{prefix}.{2 * i}.weight"] = w
            tensors[f"{prefix}.{2 * i}.bias"] = b
    tensors["log_std"] = state[log_std[0]].reshape(-1)
    exported = json.loads(json.dumps(recipe))
    exported["policy"]["critic_obs_dim"] = exported["policy"]["obs_dim"]
    locotouch.save_actor_critic(out, exported, tensors, "rllib")


def check_export(algo: Any, policy: locotouch.Policy, recipe: dict) -> None:
    """The exported policy's actions are RLlib's module's mean actions (to float32 rounding)."""
    import torch

    obs = np.random.default_rng(0).standard_normal((16, recipe["policy"]["obs_dim"]))
    obs = obs.astype(np.float32)
    actions = recipe["policy"]["actions"]

    def rllib_means(learner: Any) -> np.ndarray:
        module = learner.module["default_policy"]
        with torch.no_grad():
            out = module.forward_inference({"obs": torch.from_numpy(obs)})
        return out["action_dist_inputs"][:, :actions].numpy()

    results = algo.learner_group.foreach_learner(rllib_means)
    theirs = results[0] if isinstance(results, list) else next(iter(results)).get()
    ours = policy.act(obs)
    error = float(np.max(np.abs(ours - theirs)))
    if error > 1e-4:
        raise RuntimeError(f"the exported policy differs from RLlib's by {error:.3g}")
    print(f"export checked: our policy = RLlib's mean action (max difference {error:.2g})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--task", default="teacher")
    ap.add_argument("--envs", type=int, default=64, help="robots stepped an iteration")
    ap.add_argument("--env-runners", type=int, default=1, help="RLlib env runner actors")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--iterations", type=int, default=100000)
    ap.add_argument("--budget-minutes", type=float, default=10.0)
    ap.add_argument("--eval-trajectories", type=int, default=1000)
    ap.add_argument("--out", type=Path, default=Path("runs/rllib_teacher"))
    args = ap.parse_args()
    import ray
    from ray.tune.registry import register_env

    recipe = json.loads(
        native.train_recipe_json(
            args.task,
            json.dumps({"train_env": {"envs": args.envs, "seed": args.seed},
                        "policy": {"seed": args.seed}}),
        )
    )
    ray.init(
        address="local",
        _node_ip_address="127.0.0.1",
        include_dashboard=False,
        num_cpus=max(args.env_runners, 1) + 1,
        log_to_driver=False,
    )
    register_env("locotouch-actor", make_env)
    algo = ppo_config(recipe, args).build_algo()
    start = time.monotonic()
    deadline = start + 60 * args.budget_minutes
    curve = []
    done = 0
    while done < args.iterations and time.monotonic() < deadline:
        result = algo.train()
        done += 1
        runners = result.get("env_runners", {})
        curve.append({
            "iteration": done,
            "minutes": (time.monotonic() - start) / 60,
            "samples": int(runners.get("num_env_steps_sampled_lifetime", 0)),
            "mean_return": float(runners.get("episode_return_mean", math.nan)),
            "mean_episode_length": float(runners.get("episode_len_mean", math.nan)),
        })
        if done % 10 == 0 or done == 1:
            print(json.dumps(curve[-1]), flush=True)
    ours = args.out / "ours"
    export(algo, recipe, ours)
    policy = locotouch.load_policy(ours)
    check_export(algo, policy, recipe)
    algo.stop()
    ray.shutdown()
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "curve.json").write_text(json.dumps(curve, indent=1))
    table = policy.evaluate(
        trajectories=args.eval_trajectories, worlds=min(1000, args.eval_trajectories)
    )
    (args.out / "eval.json").write_text(json.dumps(table, indent=1))
    print("B-5s B-10s T-5s T-10s (%):", table["row"])


if __name__ == "__main__":
    main()
