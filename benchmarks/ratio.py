"""Key ratio only, in one process, interleaved (scipy, rattlejax, scipy): lanes/s of the
paper-I 10 s sweep (1024 freqs 0.5-38 Hz). Run when the machine is quiet:
`.venv/bin/python benchmarks/ratio.py`. Compile excluded (a warm-up sweep first)."""

import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
import rattlejax as rj  # noqa: E402
from scipy_baseline import scipy_lane  # noqa: E402

B = rj.PRESETS["paper-I"]
F = np.linspace(0.5, 38.0, 1024)
IDX = np.arange(32, 1024, 128)  # 8 lanes spread over the band


def scipy_rate(style="python", idx=IDX):
    t = time.perf_counter()
    for i in idx:
        scipy_lane(B, F[i], method="DOP853", rtol=1e-8, atol=1e-10, rhs_style=style)
    return len(idx) / (time.perf_counter() - t)


def rj_rate(**kw):
    rj.sweep(B, F[-256:], chunk_size=256, progress=False, **kw)
    t = time.perf_counter()
    rj.sweep(B, F, chunk_size=256, progress=False, **kw)
    return 1024 / (time.perf_counter() - t)


if __name__ == "__main__":
    s1 = scipy_rate()
    r = {name: rj_rate(**kw) for name, kw in {
        "fixed-dopri8 spp 12": dict(method="fixed-dopri8", steps_per_period=12),
        "dopri8 adaptive": dict(method="dopri8", rtol=1e-8, atol=1e-10),
        "rk4 spp 40": dict(method="rk4"),
    }.items()}
    s2 = scipy_rate()
    s = 0.5 * (s1 + s2)
    print(f"scipy DOP853 (python RHS): {s1:.3f}, {s2:.3f} lanes/s")
    for k, v in r.items():
        print(f"{k:22s} {v:8.1f} lanes/s  = {v / s:6.1f} x scipy DOP853")
