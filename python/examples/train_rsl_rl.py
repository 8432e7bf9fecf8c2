"""Train our environment with rsl_rl's PPO (the authors' learner) through the wrapper, then
evaluate the result with the paper's protocol in Rust.

    pip install "./python[rsl_rl]"
    python python/examples/train_rsl_rl.py --task teacher --envs 256 --budget-minutes 10 \
        --out runs/rsl_rl_teacher

rsl_rl's runner gets our recipe's hyper-parameters (examples/train.rs's defaults: 24 steps a
world, 5 epochs of 4 mini-batches, learning rate 1e-3 adapted to a KL of 0.01, gamma 0.99,
lambda 0.95, clip 0.2, entropy 0.01, ELU networks 256-128-64, initial std 1), so the two
learners differ in their code alone. At the end the actor and critic are written as one of
our checkpoints (`config.json` + `ppo_last.safetensors` in `--out/ours`): `locotouch.load_policy`
reads it, and its `evaluate` runs the paper's B/T success protocol on it.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np
import torch
from rsl_rl.runners import OnPolicyRunner

import locotouch
from locotouch import _locotouch as native
from locotouch.rsl_rl import RslRlVecEnv


def train_cfg(recipe: dict) -> dict:
    ppo, policy = recipe["ppo"], recipe["policy"]
    return {
        "num_steps_per_env": ppo["steps_per_env"],
        "save_interval": 100000,
        "obs_groups": {"actor": ["actor"], "critic": ["critic"]},
        "algorithm": {
            "class_name": "PPO",
            "num_learning_epochs": ppo["epochs"],
            "num_mini_batches": ppo["minibatches"],
            "learning_rate": ppo["learning_rate"],
            "schedule": "adaptive",
            "desired_kl": ppo["schedule"]["adaptive"]["kl_target"],
            "gamma": ppo["gamma"],
            "lam": ppo["lambda"],
            "clip_param": ppo["clip"],
            "entropy_coef": ppo["entropy_coef"],
            "value_loss_coef": ppo["value_coef"],
            "use_clipped_value_loss": ppo["clipped_value_loss"],
            "max_grad_norm": ppo["max_grad_norm"],
        },
        "actor": {
            "class_name": "MLPModel",
            "hidden_dims": policy["actor_hidden"],
            "activation": "elu",
            "distribution_cfg": {
                "class_name": "GaussianDistribution",
                "init_std": policy["initial_std"],
            },
        },
        "critic": {
            "class_name": "MLPModel",
            "hidden_dims": policy["critic_hidden"],
            "activation": "elu",
        },
    }


class Tally(RslRlVecEnv):
    """The wrapper, keeping the last 200 ended episodes' returns and lengths (the Rust
    trainer's `mean_return` and `mean_episode_length` window)."""

    def __init__(self, env: locotouch.VectorEnv) -> None:
        super().__init__(env)
        self._ret = torch.zeros(self.num_envs)
        self._len = torch.zeros(self.num_envs)
        self.ended: list[tuple[float, float]] = []

    def step(self, actions: torch.Tensor):  # type: ignore[override]
        obs, rew, dones, extras = super().step(actions)
        self._ret += rew
        self._len += 1
        for i in torch.nonzero(dones).flatten().tolist():
            self.ended.append((float(self._ret[i]), float(self._len[i])))
        self._ret[dones > 0] = 0
        self._len[dones > 0] = 0
        self.ended = self.ended[-200:]
        return obs, rew, dones, extras


def linears(module: torch.nn.Module) -> list[torch.nn.Linear]:
    return [m for m in module.modules() if isinstance(m, torch.nn.Linear)]


def export(runner: OnPolicyRunner, recipe: dict, out: Path) -> None:
    """The trained networks as our actor-critic checkpoint (`actor.<2i>.weight` ... for the
    i-th linear layer, `log_std`)."""
    alg = runner.alg
    tensors: dict[str, np.ndarray] = {}
    for prefix, net in (("actor", alg.actor), ("critic", alg.critic)):
        for i, layer in enumerate(linears(net)):
            tensors[f"{prefix}.{2 * i}.weight"] = layer.weight.detach().numpy().copy()
            tensors[f"{prefix}.{2 * i}.bias"] = layer.bias.detach().numpy().copy()
    std = [
        (name, p) for name, p in alg.actor.named_parameters() if "std" in name.lower()
    ]
    if len(std) != 1:
        raise RuntimeError(f"expected one std parameter in the actor, found {[n for n, _ in std]}")
    name, p = std[0]
    value = p.detach().numpy().astype(np.float32)
    tensors["log_std"] = value if "log" in name.lower() else np.log(value)
    locotouch.save_actor_critic(out, recipe, tensors, "rsl_rl")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--task", default="teacher")
    ap.add_argument("--envs", type=int, default=256)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--iterations", type=int, default=100000)
    ap.add_argument("--budget-minutes", type=float, default=10.0)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--eval-trajectories", type=int, default=1000)
    ap.add_argument("--out", type=Path, default=Path("runs/rsl_rl_teacher"))
    args = ap.parse_args()
    torch.manual_seed(args.seed)
    torch.set_num_threads(args.threads)
    recipe = json.loads(
        native.train_recipe_json(
            args.task,
            json.dumps({"train_env": {"envs": args.envs, "seed": args.seed},
                        "policy": {"seed": args.seed}}),
        )
    )
    vec = locotouch.VectorEnv(
        args.envs, config=recipe["env"], seed=args.seed, num_threads=args.threads
    )
    env = Tally(vec)
    runner = OnPolicyRunner(env, train_cfg(recipe), log_dir=None, device="cpu")
    start = time.monotonic()
    deadline = start + 60 * args.budget_minutes
    done, chunk = 0, 10
    curve = []
    while done < args.iterations and time.monotonic() < deadline:
        runner.learn(num_learning_iterations=chunk, init_at_random_ep_len=done == 0)
        done += chunk
        rew = [r for r, _ in env.ended]
        lens = [n for _, n in env.ended]
        curve.append({
            "iteration": done,
            "minutes": (time.monotonic() - start) / 60,
            "samples": done * args.envs * recipe["ppo"]["steps_per_env"],
            "mean_return": float(np.mean(rew)) if rew else math.nan,
            "mean_episode_length": float(np.mean(lens)) if lens else math.nan,
        })
        print(json.dumps(curve[-1]), flush=True)
    ours = args.out / "ours"
    export(runner, recipe, ours)
    (args.out / "curve.json").write_text(json.dumps(curve, indent=1))
    policy = locotouch.load_policy(ours)
    table = policy.evaluate(trajectories=args.eval_trajectories, worlds=min(1000, args.eval_trajectories))
    (args.out / "eval.json").write_text(json.dumps(table, indent=1))
    print("B-5s B-10s T-5s T-10s (%):", table["row"])


if __name__ == "__main__":
    main()
