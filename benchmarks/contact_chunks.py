"""How many contact lanes a chunk should hold: a vmapped chunk against lanes run one by one.

A chunk of lanes is one `vmap` of the lane program. The contact integrator is a
`lax.while_loop` whose length differs between lanes (each lane takes its own steps, events
and transitions), so under `vmap` every lane of a chunk steps until the slowest one ends, and
its `lax.cond`s (event location, transitions, the window integral) become selects that
compute both branches at every step. This script runs the same lanes (paper-I,
`paper_drag("cgs")`, `CoulombContact(0.3, 0.3)`, 1.5 g, 8 frequencies 10-20 Hz, 1 s,
rtol 1e-8, 0.5 s) one after the other (`lax.map`, the contact sweep's way; one chunk of 8)
and vmapped in chunks of 2 (`run_lanes`, in this process), each after a first call that
compiles it, and writes the wall times to `benchmarks/contact_chunks.json`.

    python benchmarks/contact_chunks.py     # about 6 minutes on one core (mostly compiling)
"""

from __future__ import annotations

import json
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
OUT = os.path.join(HERE, "contact_chunks.json")


def main():
    import jax

    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp

    import rattlejax as rj
    from rattlejax import _cache, _runner
    from rattlejax import _contact_sweep as CS

    _cache.use(None)  # compile here: the times are the measurement
    body = rj.PRESETS["paper-I"]
    freqs = np.linspace(10.0, 20.0, 8)
    L = freqs.size
    y0 = np.asarray(rj.contact_state(rj.upright_state(), body))
    lanes = CS._Lanes(body=None, freq=freqs, amp=np.full(L, 1.5 * 9.81), y0=np.repeat(y0[None], L, axis=0))
    shared = CS._Shared(
        drag=rj.paper_drag("cgs"),
        g=jnp.asarray(9.81),
        t1=jnp.asarray(T1),
        window=jnp.asarray([T1 / 2, T1]),
        rtol=jnp.asarray(1e-8),
        atol=jnp.asarray(1e-10),
        dtmax_periods=jnp.asarray(0.1),
        mu=jnp.asarray(0.3),
        restitution=jnp.asarray(0.3),
        body=body,
    )
    cfg = CS._Cfg(40_000, True, True)
    rows: list[dict] = []
    res = dict(lanes=L, t1=T1, freqs=freqs.tolist(), cpu=os.cpu_count(), rows=rows)
    for sequential, C in ((True, 8), (False, 2)):
        CS._lane.sequential = sequential
        _runner._jit_chunk.cache_clear()
        _cache.chunk_program.cache_clear()
        kw = dict(cost=freqs, chunk_size=C, progress=False, executor=None)
        t = time.perf_counter()
        _runner.run_lanes(CS._lane, cfg, jax.tree_util.tree_map(lambda x: x[:C], lanes), shared, n_lanes=C, **kw)
        first = time.perf_counter() - t
        t = time.perf_counter()
        flat, _ = _runner.run_lanes(CS._lane, cfg, lanes, shared, n_lanes=L, **kw)
        wall = time.perf_counter() - t
        row = dict(
            batching="lax.map (one lane after the other)" if sequential else "vmap",
            chunk=C,
            compile_and_first_chunk_s=first,
            wall_s=wall,
            steps=(flat["num_steps"] + flat["num_steps_coarse"]).tolist(),
        )
        rows.append(row)
        print(row, file=sys.stderr, flush=True)
        with open(OUT, "w") as fh:
            json.dump(res, fh, indent=1)
    CS._lane.sequential = True


T1 = 0.5

if __name__ == "__main__":
    main()
