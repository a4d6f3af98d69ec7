"""Compile cost of the linear design stage: label once + closed form (what design_for_resonance does) against optimising
predicted_resonance_hz directly. Run each variant in a fresh process:
    .venv/bin/python benchmarks/design_compile.py cf; .venv/bin/python benchmarks/design_compile.py direct
Prints process CPU seconds (less sensitive to a loaded machine than wall time)."""

import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
import optax

jax.config.update("jax_enable_x64", True)
import rattlejax as rj
from rattlejax import _design as D

b = rj.PRESETS["paper-I"]
free = ("a1", "a2", "a3", "delta")
cons = rj.DesignConstraints()
ca = cons.arrays()
base = jnp.asarray(np.r_[D.params_from_body(b)[:6], 0.2, 0.2, 0.2])
z0 = jnp.asarray(np.random.default_rng(0).normal(0, 1.5, (16, 4)))
which = sys.argv[1]
x0 = jax.block_until_ready(jax.jit(lambda z: D._decode_batch(z, base, free, ca, False))(z0))
t = time.process_time()
w = time.time()
if which == "cf":
    lab = D._true_resonance_batch(x0, jnp.asarray(9.81), "solid")[1]
    run = D._linear_runner(free, "solid", False, 9.81, 300, 20)
    o = run(z0, base, ca, lab, jnp.log(25.0), jnp.full(16, 0.1))
    jax.block_until_ready(o)
    xs = o[1]
    o2 = D._true_resonance_batch(xs, jnp.asarray(9.81), "solid")
    jax.block_until_ready(o2)
else:
    steps = 300

    def rfun(z):
        x, *_ = D._decode(z, base, free, ca, False)
        return jnp.log(rj.predicted_resonance_hz(D.body_from_params(x, "solid"))) - jnp.log(25.0)

    def one(z0, lr):
        opt = optax.adam(optax.exponential_decay(lr, steps, 1e-2))
        st = opt.init(z0)
        vg = jax.value_and_grad(lambda z: rfun(z) ** 2)

        def step(c, _):
            z, st = c
            l, g = vg(z)
            g = jnp.where(jnp.isfinite(g), g, 0.0)
            u, st = opt.update(g, st, z)
            return (optax.apply_updates(z, u), st), l

        (z, _), h = jax.lax.scan(step, (z0, st), None, length=steps)
        vgr = jax.value_and_grad(rfun)

        def pol(z, _):
            r, gr = vgr(z)
            dz = -r * gr / (gr @ gr + 1e-30)
            return z + dz, r**2

        z, h2 = jax.lax.scan(pol, z, None, length=20)
        return z, jnp.concatenate([h, h2]), rfun(z)

    o = jax.jit(jax.vmap(one))(z0, jnp.full(16, 0.1))
    jax.block_until_ready(o)
print(which, "cpu", time.process_time() - t, "wall", time.time() - w)
