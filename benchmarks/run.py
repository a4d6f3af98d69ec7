"""rattlejax benchmarks (`make bench`): the paper-I 10 s sweep against a scipy loop.

Prints a Markdown report and writes benchmarks/results.json. Timings on a shared CPU are
noisy: the scipy and rattlejax timings of one ratio are taken in this one process,
interleaved, so that both see the same load. Never asserted anywhere.

Options: --quick (fewer scipy lanes, no 100k-lane memory run).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import time

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

import rattlejax as rj  # noqa: E402
from scipy_baseline import make_rhs, scipy_lane  # noqa: E402

QUICK = "--quick" in sys.argv
BODY = rj.PRESETS["paper-I"]
FREQS = np.linspace(0.5, 38.0, 1024)
REF_IDX = np.arange(0, 1024, 64)  # 16 reference lanes spread over the band
TOL = dict(rtol=1e-8, atol=1e-10)
RESULTS: dict = {"machine": f"{os.cpu_count()} CPU cores (shared), jax {jax.__version__}"}


def timed(fn, *a, **k):
    t = time.perf_counter()
    out = fn(*a, **k)
    return out, time.perf_counter() - t


def main():
    # --- the RHS of the baseline is the same physics ------------------------------------
    y = np.array([0.3, -0.2, 5.0, 0.05, 0.03, -np.sqrt(1 - 0.05**2 - 0.03**2)])
    m = rj.Model(BODY, rj.Sinusoid(3.0, 19.0))
    d = np.max(np.abs(np.array(make_rhs(BODY, 3.0, 19.0)(0.37, list(y))) - np.asarray(rj.vector_field(0.37, jnp.asarray(y), m))))
    RESULTS["baseline_rhs_max_diff"] = float(d)

    # --- reference -------------------------------------------------------------------------
    ref, t_ref = timed(rj.sweep, BODY, FREQS[REF_IDX], method="dopri8", rtol=1e-12, atol=1e-14,
                       chunk_size=16, progress=False)
    ref = ref.spin.values
    RESULTS["reference"] = {"method": "diffrax Dopri8 rtol 1e-12 atol 1e-14", "lanes": len(REF_IDX), "s": t_ref}

    # --- scipy loop (subset, extrapolated) ------------------------------------------------
    sc_idx = REF_IDX[::2] if not QUICK else REF_IDX[::4]

    def scipy_run(method, style="python", idx=None):
        idx = sc_idx if idx is None else idx
        errs, nfev, t0 = [], [], time.perf_counter()
        for i in idx:
            s, nf, st = scipy_lane(BODY, FREQS[i], method=method, rhs_style=style, **TOL)
            errs.append(abs(s - ref[list(REF_IDX).index(i)]))
            nfev.append(nf)
        el = time.perf_counter() - t0
        return dict(s_per_lane=el / len(idx), lanes_per_s=len(idx) / el, max_err=float(max(errs)),
                    nfev_per_lane=float(np.mean(nfev)), lanes_timed=len(idx), rhs=style)

    sc = {"DOP853": [scipy_run("DOP853")], "RK45": [scipy_run("RK45")],
          "DOP853 numpy-RHS": [scipy_run("DOP853", "numpy", REF_IDX[[3, 11]])]}

    # --- rattlejax -------------------------------------------------------------------------
    configs = {
        "dopri8 adaptive": dict(method="dopri8", **TOL),
        "fixed-dopri8 spp 12": dict(method="fixed-dopri8", steps_per_period=12),
        "fixed-dopri8 spp 8": dict(method="fixed-dopri8", steps_per_period=8),
        "rk4 spp 40": dict(method="rk4", steps_per_period=40),
    }
    rjres = {}
    for name, kw in configs.items():
        C = 256
        # compile time apart: first call on one chunk minus a second call on it
        _, t_a = timed(rj.sweep, BODY, FREQS[-C:], chunk_size=C, progress=False, **kw)
        _, t_b = timed(rj.sweep, BODY, FREQS[-C:], chunk_size=C, progress=False, **kw)
        ds, t = timed(rj.sweep, BODY, FREQS, chunk_size=C, progress=False, **kw)
        err = np.max(np.abs(ds.spin.values[REF_IDX] - ref))
        rjres[name] = dict(lanes_per_s=1024 / t, s_total=t, compile_s=max(t_a - t_b, 0.0), max_err=float(err),
                           steps_per_lane=float(ds.num_steps.mean()), failed=int(ds.failed.sum()))
        print(name, rjres[name], flush=True)
    RESULTS["rattlejax"] = rjres

    # scipy again, so both sides of the ratio see the same load
    sc["DOP853"].append(scipy_run("DOP853"))
    RESULTS["scipy"] = {k: {**v[0], "lanes_per_s": float(np.mean([x["lanes_per_s"] for x in v])),
                            "runs": [x["lanes_per_s"] for x in v]} for k, v in sc.items()}
    base = RESULTS["scipy"]["DOP853"]["lanes_per_s"]
    for name, r in rjres.items():
        r["x_scipy_dop853"] = r["lanes_per_s"] / base

    # --- lane ordering and chunk size (fixed-dopri8 spp 12) ---------------------------------
    kw = configs["fixed-dopri8 spp 12"]
    rng = np.random.default_rng(0)
    shuffled = rng.permutation(FREQS)
    order = {}
    for srt in (True, False):
        _, t = timed(rj.sweep, BODY, shuffled, chunk_size=256, sort_lanes=srt, progress=False, **kw)
        order["sorted" if srt else "unsorted (random order)"] = 1024 / t
    kwa = configs["dopri8 adaptive"]
    for srt in (True, False):
        _, t = timed(rj.sweep, BODY, shuffled[:512], chunk_size=256, sort_lanes=srt, progress=False, **kwa)
        order[("adaptive sorted" if srt else "adaptive unsorted")] = 512 / t
    RESULTS["lane_order_lanes_per_s"] = order
    chunks = {}
    for C in (64, 256, 1024):
        rj.sweep(BODY, FREQS[:C], chunk_size=C, progress=False, **kw)  # compile
        _, t = timed(rj.sweep, BODY, FREQS, chunk_size=C, progress=False, **kw)
        chunks[C] = 1024 / t
    RESULTS["chunk_size_lanes_per_s"] = chunks

    # --- the cost of a compiled per-lane loop ------------------------------------------------
    n = 4096
    Y = jnp.broadcast_to(jnp.asarray(y), (n, 6))
    f = jax.jit(jax.vmap(lambda yy: rj.vector_field(0.37, yy, m)))
    f(Y).block_until_ready()
    reps = 200
    t0 = time.perf_counter()
    for _ in range(reps):
        f(Y).block_until_ready()
    per_eval = (time.perf_counter() - t0) / (reps * n)
    r = rjres["fixed-dopri8 spp 12"]
    ideal = per_eval * 12 * r["steps_per_lane"]
    RESULTS["per_lane_loop"] = dict(us_per_eval=per_eval * 1e6, evals_per_lane=12 * r["steps_per_lane"],
                                    ideal_lanes_per_s=1 / ideal, fraction_reached=r["lanes_per_s"] * ideal)

    # --- two host devices = two cores, shard_map ------------------------------------------------
    code = textwrap.dedent(
        f"""
        import time, numpy as np, rattlejax as rj
        b = rj.PRESETS["paper-I"]; f = np.linspace(0.5, 38.0, 1024)
        kw = dict(method="fixed-dopri8", steps_per_period=12, chunk_size=256, progress=False)
        rj.sweep(b, f[-256:], **kw)
        t = time.perf_counter(); rj.sweep(b, f, **kw); print(1024 / (time.perf_counter() - t))
        """
    )
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    RESULTS["two_devices_lanes_per_s"] = float(p.stdout.strip().splitlines()[-1]) if p.returncode == 0 else p.stderr[-500:]

    # --- memory: 100k lanes in bounded memory ---------------------------------------------------
    if not QUICK:
        code = textwrap.dedent(
            """
            import resource, time, numpy as np, rattlejax as rj
            b = rj.PRESETS["paper-I"]
            def rss(): return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
            rj.sweep(b, np.linspace(0.5, 38, 1024), t1=0.1, method="fixed-dopri8", chunk_size=1024, progress=False)
            r0 = rss(); t = time.perf_counter()
            ds = rj.sweep(b, np.linspace(0.5, 38, 100_000), t1=0.1, method="fixed-dopri8", chunk_size=1024,
                          progress=False)
            print(r0, rss(), time.perf_counter() - t, int(ds.failed.sum()))
            """
        )
        p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
        if p.returncode == 0:
            r0, r1, t, nf = p.stdout.split()
            RESULTS["memory_100k"] = dict(rss_after_1k_MiB=float(r0), rss_after_100k_MiB=float(r1), s=float(t),
                                          failed=int(nf), note="t1 = 0.1 s (memory does not depend on t1 on the fixed path)")
        else:
            RESULTS["memory_100k"] = p.stderr[-500:]

    with open(os.path.join(os.path.dirname(__file__), "results.json"), "w") as fh:
        json.dump(RESULTS, fh, indent=2, default=float)
    print(json.dumps(RESULTS, indent=2, default=float))


if __name__ == "__main__":
    main()
