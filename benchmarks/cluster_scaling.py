"""Lanes/s of `rattlejax.sweep` on a local Dask cluster of 1 and 2 worker processes, and here.

    python benchmarks/cluster_scaling.py [--lanes 512] [--t1 10]

The default sweep (method="auto", tol=1e-6) of paper-I at 3 m/s^2 over 0.5-38 Hz. Each
configuration runs once to compile (on every worker) and is then timed; compile time is
reported apart.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lanes", type=int, default=512)
    ap.add_argument("--t1", type=float, default=10.0)
    ap.add_argument("--chunk-size", type=int, default=64)
    args = ap.parse_args()

    import distributed

    import rattlejax as rj

    body = rj.PRESETS["paper-I"]
    freqs = np.linspace(0.5, 38.0, args.lanes)
    kw = dict(t1=args.t1, chunk_size=args.chunk_size, progress=False)
    print(f"machine: {os.cpu_count()} cores, {cpu_model()}; {args.lanes} lanes, t1 = {args.t1} s")
    rows = []

    def timed(label, **extra):
        t = time.perf_counter()
        rj.sweep(body, freqs, **kw, **extra)
        first = time.perf_counter() - t
        t = time.perf_counter()
        ds = rj.sweep(body, freqs, **kw, **extra)
        run = time.perf_counter() - t
        rows.append((label, args.lanes / run, first - run))
        print(f"{label:28s} {args.lanes / run:8.1f} lanes/s   (compile and start-up {first - run:5.1f} s)")
        return ds

    ref = timed("here, all local devices")
    for n in (1, 2):
        with (
            distributed.LocalCluster(
                n_workers=n,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                silence_logs=40,
                env={"JAX_NUM_CPU_DEVICES": "1"},
            ) as cluster,
            distributed.Client(cluster) as client,
        ):
            ds = timed(f"Dask, {n} worker process{'es' if n > 1 else ''}", executor=client)
            assert np.array_equal(ds.spin.values, ref.spin.values), "cluster result differs from the local one"
    per_worker = rows[1][1]
    print(
        f"a million-lane study at {per_worker:.0f} lanes/s per worker: "
        f"{1e6 / per_worker / 3600:.1f} worker-hours ({1e6 / per_worker / 3600 / 64:.2f} h on 64 workers)"
    )


if __name__ == "__main__":
    main()
