"""Golden values for locotouch-policy's layers, computed with JAX (CPU, float64).

Run from the crate folder:  python3 scripts/make_golden.py   (writes golden/layers.json)
Needs: pip install jax numpy.  The Rust test (tests/golden.rs) reads the JSON; it needs no Python.

Every case stores its inputs and parameters, the forward output, and the gradients of
loss = sum(output * probe) with respect to each parameter and the input, in PyTorch's layouts
(Linear weight [out, in], Conv2d weight [out, in, k, k], GRU gates r, z, n).
"""
import json
import os

import jax
import jax.numpy as jnp
import numpy as np

jax.config.update("jax_enable_x64", True)
rng = np.random.default_rng(20261213)


def arr(*shape):
    return rng.uniform(-1.0, 1.0, size=shape)


def pack(x):
    return {"shape": list(np.shape(x)), "data": np.asarray(x, dtype=np.float64).ravel().tolist()}


cases = {}

# Linear [batch 3, in 5] -> [3, 4]
x, w, b = arr(3, 5), arr(4, 5), arr(4)
probe = arr(3, 4)
f = lambda x, w, b: jnp.sum((x @ w.T + b) * probe)
gx, gw, gb = jax.grad(f, argnums=(0, 1, 2))(x, w, b)
cases["linear"] = {"x": pack(x), "weight": pack(w), "bias": pack(b), "probe": pack(probe), "y": pack(x @ w.T + b),
                   "grad_x": pack(gx), "grad_weight": pack(gw), "grad_bias": pack(gb)}

# Activations
x = arr(40)
probe = arr(40)
for name, fn in [("elu", jax.nn.elu), ("relu", jax.nn.relu)]:
    g = jax.grad(lambda x: jnp.sum(fn(x) * probe))(x)
    cases[name] = {"x": pack(x), "probe": pack(probe), "y": pack(fn(x)), "grad_x": pack(g)}

# Conv2d, stride 1, no padding: [2, 3, 6, 5] -> [2, 4, 4, 3] with k = 3
x, w, b = arr(2, 3, 6, 5), arr(4, 3, 3, 3), arr(4)
def conv(x, w, b):
    y = jax.lax.conv_general_dilated(x, w, (1, 1), "VALID", dimension_numbers=("NCHW", "OIHW", "NCHW"))
    return y + b[None, :, None, None]
y = conv(x, w, b)
probe = arr(*y.shape)
gx, gw, gb = jax.grad(lambda x, w, b: jnp.sum(conv(x, w, b) * probe), argnums=(0, 1, 2))(x, w, b)
cases["conv2d"] = {"x": pack(x), "weight": pack(w), "bias": pack(b), "probe": pack(probe), "y": pack(y),
                   "grad_x": pack(gx), "grad_weight": pack(gw), "grad_bias": pack(gb)}

# MaxPool 2x2 stride 2 (floor): [2, 3, 5, 4] -> [2, 3, 2, 2]
x = arr(2, 3, 5, 4)
def pool(x):
    return jax.lax.reduce_window(x, -jnp.inf, jax.lax.max, (1, 1, 2, 2), (1, 1, 2, 2), "VALID")
y = pool(x)
probe = arr(*y.shape)
gx = jax.grad(lambda x: jnp.sum(pool(x) * probe))(x)
cases["maxpool2d"] = {"x": pack(x), "probe": pack(probe), "y": pack(y), "grad_x": pack(gx)}

# GRU (PyTorch equations), sequence of 4 steps, batch 2, input 3, hidden 5, h0 = 0;
# loss = sum_t <h_t, probe_t>.
T, B, I, H = 4, 2, 3, 5
xs, wih, whh, bih, bhh = arr(T, B, I), arr(3 * H, I), arr(3 * H, H), arr(3 * H), arr(3 * H)
def gru_seq(xs, wih, whh, bih, bhh):
    h = jnp.zeros((B, H))
    out = []
    for t in range(T):
        gi = xs[t] @ wih.T + bih
        gh = h @ whh.T + bhh
        r = jax.nn.sigmoid(gi[:, :H] + gh[:, :H])
        z = jax.nn.sigmoid(gi[:, H:2 * H] + gh[:, H:2 * H])
        n = jnp.tanh(gi[:, 2 * H:] + r * gh[:, 2 * H:])
        h = (1 - z) * n + z * h
        out.append(h)
    return jnp.stack(out)
hs = gru_seq(xs, wih, whh, bih, bhh)
probe = arr(T, B, H)
grads = jax.grad(lambda *a: jnp.sum(gru_seq(*a) * probe), argnums=(0, 1, 2, 3, 4))(xs, wih, whh, bih, bhh)
cases["gru"] = {"x": pack(xs), "weight_ih": pack(wih), "weight_hh": pack(whh), "bias_ih": pack(bih), "bias_hh": pack(bhh),
                "probe": pack(probe), "y": pack(hs), "grad_x": pack(grads[0]), "grad_weight_ih": pack(grads[1]),
                "grad_weight_hh": pack(grads[2]), "grad_bias_ih": pack(grads[3]), "grad_bias_hh": pack(grads[4])}

# Diagonal Gaussian log-probability with state-independent log-std: [4, 3]
mean, log_std, actions, probe = arr(4, 3), arr(3) * 0.5, arr(4, 3), arr(4)
def logp(mean, log_std):
    z = (actions - mean) / jnp.exp(log_std)
    return jnp.sum(-0.5 * z * z - log_std - 0.5 * jnp.log(2 * jnp.pi), axis=1)
gm, gs = jax.grad(lambda m, s: jnp.sum(logp(m, s) * probe), argnums=(0, 1))(mean, log_std)
cases["gaussian_log_prob"] = {"mean": pack(mean), "log_std": pack(log_std), "actions": pack(actions), "probe": pack(probe),
                              "y": pack(logp(mean, log_std)), "grad_mean": pack(gm), "grad_log_std": pack(gs),
                              "entropy": float(jnp.sum(log_std + 0.5 + 0.5 * jnp.log(2 * jnp.pi)))}

os.makedirs("golden", exist_ok=True)
with open("golden/layers.json", "w") as fh:
    json.dump({"generator": "scripts/make_golden.py (JAX %s, float64)" % jax.__version__, "cases": cases}, fh)
print("wrote golden/layers.json with", len(cases), "cases")
