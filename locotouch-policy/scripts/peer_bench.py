"""The CPU peers of examples/bench_nets.rs, same shapes, one line per row `<name> <microseconds>`.

  taskset -c 0 python3 scripts/peer_bench.py --threads 1
  taskset -c 0,1 python3 scripts/peer_bench.py --threads 2

Inference rows run in ONNX Runtime (graphs built here with onnx.helper); training rows run in
JAX on CPU, jit-compiled: `--jax pinned` (the default) turns XLA's Eigen pool off at one thread,
`--jax plain` leaves XLA as installed (no flags, as a new user runs it) and adds the PPO update
written with optax (`ppo_update_b4096@optax`). Needs: pip install numpy onnx onnxruntime jax
(and optax for --jax plain).
"""
import argparse
import os
import sys
import time

ap = argparse.ArgumentParser()
ap.add_argument("--threads", type=int, default=1)
ap.add_argument("--reps", type=float, default=1.0)
ap.add_argument("--jax", choices=["pinned", "plain"], default="pinned",
                help="pinned: XLA's Eigen thread pool off at 1 thread (the flags this script "
                     "always set); plain: XLA as installed, no flags (what a new user runs), and "
                     "the PPO update also written with optax")
ap.add_argument("--only", choices=["all", "jax", "onnx"], default="all",
                help="jax: the JAX rows alone (the ONNX Runtime rows do not depend on --jax); "
                     "onnx: the ONNX Runtime rows alone")
args = ap.parse_args()
if args.jax == "pinned":
    os.environ["XLA_FLAGS"] = "--xla_cpu_multi_thread_eigen=%s" % (
        "false" if args.threads == 1 else "true")

import numpy as np  # noqa: E402
import onnx  # noqa: E402
import onnxruntime as ort  # noqa: E402
from onnx import TensorProto, helper, numpy_helper  # noqa: E402

rng = np.random.default_rng(0)


def median_us(reps, f):
    f()
    ts = []
    for _ in range(max(3, int(reps * args.reps))):
        t = time.perf_counter()
        f()
        ts.append((time.perf_counter() - t) * 1e6)
    ts.sort()
    return ts[len(ts) // 2]


def init(name, *shape):
    bound = 1.0 / np.sqrt(shape[-1] if len(shape) > 1 else 64)
    return numpy_helper.from_array(rng.uniform(-bound, bound, size=shape).astype(np.float32), name)


def mlp_nodes(prefix, x, dims, inits, nodes, last_act=False):
    for k in range(len(dims) - 1):
        w, b = f"{prefix}{k}.w", f"{prefix}{k}.b"
        inits += [init(w, dims[k + 1], dims[k]), init(b, dims[k + 1])]
        y = f"{prefix}{k}.y"
        nodes.append(helper.make_node("Gemm", [x, w, b], [y], transB=1))
        x = y
        if k + 2 < len(dims) or last_act:
            a = f"{prefix}{k}.a"
            nodes.append(helper.make_node("Elu", [x], [a], alpha=1.0))
            x = a
    return x


def session(graph):
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    onnx.checker.check_model(model)
    so = ort.SessionOptions()
    so.intra_op_num_threads = args.threads
    so.inter_op_num_threads = 1
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    return ort.InferenceSession(model.SerializeToString(), so, providers=["CPUExecutionProvider"])


def onnx_rows():
    """The inference rows, in ONNX Runtime."""
    # Teacher actor: 348 -> 512 -> 256 -> 128 -> 12, ELU.
    inits, nodes = [], []
    y = mlp_nodes("actor", "obs", [348, 512, 256, 128, 12], inits, nodes)
    g = helper.make_graph(nodes, "teacher", [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["B", 348])],
                          [helper.make_tensor_value_info(y, TensorProto.FLOAT, ["B", 12])], inits)
    teacher = session(g)
    x1 = rng.uniform(-1, 1, (1, 348)).astype(np.float32)
    x4096 = rng.uniform(-1, 1, (4096, 348)).astype(np.float32)
    print("teacher_forward_b1 %.1f" % median_us(2000, lambda: teacher.run(None, {"obs": x1})), flush=True)
    print("teacher_forward_b4096 %.1f" % median_us(20, lambda: teacher.run(None, {"obs": x4096})), flush=True)

    # Student step at batch 1: CNN -> Linear 64 -> GRU 512 (one step, state carried) -> MLP -> backbone.
    inits, nodes = [], []
    inits += [init("c1.w", 24, 2, 4, 4), init("c1.b", 24), init("c2.w", 24, 24, 3, 3), init("c2.b", 24),
              init("c3.w", 24, 24, 2, 2), init("c3.b", 24)]
    nodes += [helper.make_node("Conv", ["tac", "c1.w", "c1.b"], ["c1"]), helper.make_node("Relu", ["c1"], ["r1"]),
              helper.make_node("MaxPool", ["r1"], ["p1"], kernel_shape=[2, 2], strides=[2, 2]),
              helper.make_node("Conv", ["p1", "c2.w", "c2.b"], ["c2"]), helper.make_node("Relu", ["c2"], ["r2"]),
              helper.make_node("Conv", ["r2", "c3.w", "c3.b"], ["c3"]), helper.make_node("Relu", ["c3"], ["r3"]),
              helper.make_node("Flatten", ["r3"], ["flat"], axis=1)]
    e = mlp_nodes("proj", "flat", [192, 64], inits, nodes)
    inits += [numpy_helper.from_array(np.array([0], dtype=np.int64), "ax0")]
    nodes.append(helper.make_node("Unsqueeze", [e, "ax0"], ["seq"]))
    inits += [init("gru.W", 1, 1536, 64), init("gru.R", 1, 1536, 512), init("gru.B", 1, 3072)]
    nodes.append(helper.make_node("GRU", ["seq", "gru.W", "gru.R", "gru.B", "", "h0"], ["gy", "h1"], hidden_size=512,
                                  linear_before_reset=1))
    inits += [numpy_helper.from_array(np.array([1, 512], dtype=np.int64), "hshape")]
    nodes.append(helper.make_node("Reshape", ["h1", "hshape"], ["h"]))
    emb = mlp_nodes("enc", "h", [512, 256, 128, 64, 64], inits, nodes)
    nodes.append(helper.make_node("Concat", ["prop", emb], ["bbin"], axis=1))
    act = mlp_nodes("bb", "bbin", [334, 512, 256, 128, 12], inits, nodes)
    g = helper.make_graph(nodes, "student",
                          [helper.make_tensor_value_info("tac", TensorProto.FLOAT, [1, 2, 17, 13]),
                           helper.make_tensor_value_info("prop", TensorProto.FLOAT, [1, 270]),
                           helper.make_tensor_value_info("h0", TensorProto.FLOAT, [1, 1, 512])],
                          [helper.make_tensor_value_info(act, TensorProto.FLOAT, [1, 12]),
                           helper.make_tensor_value_info("h1", TensorProto.FLOAT, [1, 1, 512])], inits)
    student = session(g)
    feed = {"tac": (rng.uniform(0, 1, (1, 2, 17, 13)) < 0.1).astype(np.float32),
            "prop": rng.uniform(-1, 1, (1, 270)).astype(np.float32), "h0": np.zeros((1, 1, 512), np.float32)}


    def student_step():
        _, h = student.run(None, feed)
        feed["h0"] = h


    print("student_step_b1 %.1f" % median_us(1000, student_step), flush=True)


if args.only in ("all", "onnx"):
    onnx_rows()
if args.only == "onnx":
    sys.exit(0)

# JAX: one PPO mini-batch update on 4096 samples (actor + critic forward, clipped surrogate and
# value loss, entropy, backward, Adam), and one student training step on 16 sequences of 50.
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402


def mlp_params(key, dims):
    ps = []
    for a, b in zip(dims[:-1], dims[1:]):
        key, k1, k2 = jax.random.split(key, 3)
        bound = 1.0 / np.sqrt(a)
        ps.append((jax.random.uniform(k1, (b, a), minval=-bound, maxval=bound),
                   jax.random.uniform(k2, (b,), minval=-bound, maxval=bound)))
    return ps


def mlp(ps, x):
    for i, (w, b) in enumerate(ps):
        x = x @ w.T + b
        if i + 1 < len(ps):
            x = jax.nn.elu(x)
    return x


def adam_init(p):
    z = jax.tree_util.tree_map(jnp.zeros_like, p)
    return (z, z, 0)


def adam_step(p, g, st, lr=1e-3, b1=0.9, b2=0.999, eps=1e-8, wd=0.0):
    m, v, t = st
    t = t + 1
    m = jax.tree_util.tree_map(lambda m, g: b1 * m + (1 - b1) * g, m, g)
    v = jax.tree_util.tree_map(lambda v, g: b2 * v + (1 - b2) * g * g, v, g)
    p = jax.tree_util.tree_map(lambda p, m, v: p * (1 - lr * wd) - lr * (m / (1 - b1 ** t)) / (jnp.sqrt(v / (1 - b2 ** t)) + eps), p, m, v)
    return p, (m, v, t)


key = jax.random.PRNGKey(0)
params = {"actor": mlp_params(key, [348, 512, 256, 128, 12]), "critic": mlp_params(jax.random.PRNGKey(1), [348, 512, 256, 128, 1]),
          "log_std": jnp.zeros(12)}
B = 4096
batch = {k: jnp.asarray(v) for k, v in dict(
    obs=rng.uniform(-1, 1, (B, 348)).astype(np.float32), act=rng.uniform(-1, 1, (B, 12)).astype(np.float32),
    logp_old=rng.uniform(-20, -10, B).astype(np.float32), adv=rng.normal(size=B).astype(np.float32),
    ret=rng.normal(size=B).astype(np.float32), v_old=rng.normal(size=B).astype(np.float32)).items()}


def ppo_loss(p, b):
    mu = mlp(p["actor"], b["obs"])
    ls = p["log_std"]
    logp = jnp.sum(-0.5 * ((b["act"] - mu) / jnp.exp(ls)) ** 2 - ls - 0.5 * jnp.log(2 * jnp.pi), axis=1)
    r = jnp.exp(logp - b["logp_old"])
    surr = jnp.mean(jnp.maximum(-b["adv"] * r, -b["adv"] * jnp.clip(r, 0.8, 1.2)))
    v = mlp(p["critic"], b["obs"])[:, 0]
    vc = b["v_old"] + jnp.clip(v - b["v_old"], -0.2, 0.2)
    vl = jnp.mean(jnp.maximum((v - b["ret"]) ** 2, (vc - b["ret"]) ** 2))
    ent = jnp.sum(ls + 0.5 + 0.5 * jnp.log(2 * jnp.pi))
    return surr + vl - 0.01 * ent


@jax.jit
def ppo_update(p, st, b):
    g = jax.grad(ppo_loss)(p, b)
    norm = jnp.sqrt(sum(jnp.sum(x * x) for x in jax.tree_util.tree_leaves(g)))
    g = jax.tree_util.tree_map(lambda x: x * jnp.minimum(1.0, 1.0 / (norm + 1e-6)), g)
    return adam_step(p, g, st)


state = [params, adam_init(params)]


def run_ppo():
    p, st = ppo_update(state[0], state[1], batch)
    jax.block_until_ready(p)
    state[0], state[1] = p, st


print("ppo_update_b4096 %.1f" % median_us(10, run_ppo), flush=True)

if args.jax == "plain":
    # The same update as a new user writes it: optax's Adam behind its global-norm clip, the
    # loss and gradient from value_and_grad, the parameters and optimizer state donated.
    import functools  # noqa: E402

    import optax  # noqa: E402

    tx = optax.chain(optax.clip_by_global_norm(1.0), optax.adam(1e-3))

    @functools.partial(jax.jit, donate_argnums=(0, 1))
    def ppo_update_optax(p, opt_state, b):
        loss, g = jax.value_and_grad(ppo_loss)(p, b)
        updates, opt_state = tx.update(g, opt_state, p)
        return optax.apply_updates(p, updates), opt_state, loss

    fresh = jax.tree_util.tree_map(jnp.array, params)
    ostate = [fresh, tx.init(fresh)]

    def run_ppo_optax():
        p, st, loss = ppo_update_optax(ostate[0], ostate[1], batch)
        jax.block_until_ready(p)
        ostate[0], ostate[1] = p, st

    print("ppo_update_b4096@optax %.1f" % median_us(10, run_ppo_optax), flush=True)

T, NB = 50, 16
def conv(x, w, b):
    return jax.lax.conv_general_dilated(x, w, (1, 1), "VALID", dimension_numbers=("NCHW", "OIHW", "NCHW")) + b[None, :, None, None]


def pool(x):
    return jax.lax.reduce_window(x, -jnp.inf, jax.lax.max, (1, 1, 2, 2), (1, 1, 2, 2), "VALID")


def u(key, shape, fan):
    return jax.random.uniform(key, shape, minval=-1 / np.sqrt(fan), maxval=1 / np.sqrt(fan))


ks = jax.random.split(jax.random.PRNGKey(2), 12)
sp = {"c1": (u(ks[0], (24, 2, 4, 4), 32), u(ks[1], (24,), 32)), "c2": (u(ks[2], (24, 24, 3, 3), 216), u(ks[3], (24,), 216)),
      "c3": (u(ks[4], (24, 24, 2, 2), 96), u(ks[5], (24,), 96)), "proj": mlp_params(ks[6], [192, 64]),
      "gru": (u(ks[7], (1536, 64), 512), u(ks[8], (1536, 512), 512), u(ks[9], (1536,), 512), u(ks[10], (1536,), 512)),
      "enc": mlp_params(ks[11], [512, 256, 128, 64, 64]), "bb": mlp_params(ks[0], [334, 512, 256, 128, 12])}
seq = {"tac": jnp.asarray((rng.uniform(0, 1, (T, NB, 2, 17, 13)) < 0.1).astype(np.float32)),
       "prop": jnp.asarray(rng.uniform(-1, 1, (T, NB, 270)).astype(np.float32)),
       "lab": jnp.asarray(rng.uniform(-1, 1, (T, NB, 12)).astype(np.float32))}


def student_loss(p, s):
    x = s["tac"].reshape(T * NB, 2, 17, 13)
    x = jax.nn.relu(conv(x, *p["c1"]))
    x = pool(x)
    x = jax.nn.relu(conv(x, *p["c2"]))
    x = jax.nn.relu(conv(x, *p["c3"]))
    x = mlp(p["proj"], x.reshape(T * NB, -1)).reshape(T, NB, 64)
    wih, whh, bih, bhh = p["gru"]
    H = 512

    def cell(h, xt):
        gi = xt @ wih.T + bih
        gh = h @ whh.T + bhh
        r = jax.nn.sigmoid(gi[:, :H] + gh[:, :H])
        z = jax.nn.sigmoid(gi[:, H:2 * H] + gh[:, H:2 * H])
        n = jnp.tanh(gi[:, 2 * H:] + r * gh[:, 2 * H:])
        h = (1 - z) * n + z * h
        return h, h

    _, hs = jax.lax.scan(cell, jnp.zeros((NB, H)), x)
    e = mlp(p["enc"], hs.reshape(T * NB, H))
    a = mlp(p["bb"], jnp.concatenate([s["prop"].reshape(T * NB, 270), e], axis=1))
    return jnp.mean((a - s["lab"].reshape(T * NB, 12)) ** 2)


@jax.jit
def student_update(p, st, s):
    g = jax.grad(student_loss)(p, s)
    return adam_step(p, g, st, lr=5e-4, wd=0.01)


sstate = [sp, adam_init(sp)]


def run_student():
    p, st = student_update(sstate[0], sstate[1], seq)
    jax.block_until_ready(p)
    sstate[0], sstate[1] = p, st


print("student_train_t50_b16 %.1f" % median_us(3, run_student), flush=True)
