"""How `identify_motion` converges and how honest its intervals are, on synthetic IMU records.

The records come from the independent integrator of the tests (`tests/motion_reference.py`:
Newton-Euler with the contact force as an unknown, scipy DOP853): a paper-I-like body
with h = 1 mm and the paper's drag, spinning the wrong way at 5 rad/s so that it reverses
within the first second; 200 Hz, gyro noise 0.02 rad/s, vertical (accelerometer) noise
0.005. Free: delta, I11, com_offset, dw3 and the initial state; each seed starts 20-30 %
off (random signs).

1. Convergence against the shooting segment: one segment (single shooting), 1 s, and the
   default (2.5 periods of the fastest rocking mode, 0.25 s here).
2. Coverage: the fraction of seeds whose 95 % interval holds the truth, per parameter, and
   the mean square of (fit - truth) / standard error (1 for honest intervals).
3. Wall time per fit after the first (which compiles).

    python benchmarks/identify_motion.py [--seeds 20] [--out benchmarks/identify_motion.json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "tests"))

import test_identify_motion as T  # noqa: E402
from cluster_scaling import cpu_model  # noqa: E402 - a sibling script

import rattlejax as rj  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--convergence-seeds", type=int, default=8)
    ap.add_argument("--record-seconds", type=float, nargs="+", default=[4.0, 10.0])
    ap.add_argument("--out", default=os.path.join(HERE, "identify_motion.json"))
    a = ap.parse_args()
    out = {
        "machine": f"{os.cpu_count()} cores, {cpu_model()}",
        "record": "200 Hz, gyro 0.02 rad/s, vertical 0.005; spin reversal from -5 rad/s in the first second",
        "convergence": {},
    }
    default = rj.default_segment(T.rough_start(0)[0])
    cases = []
    for T1 in a.record_seconds:
        cases += [(T1, f"{T1:g} s record, single shooting", T1), (T1, f"{T1:g} s record, 1 s segments", 1.0)]
        cases += [(T1, f"{T1:g} s record, default ({default:.3g} s segments)", None)]
    for T1, name, seg in cases:
        t, Y = T.clean_record(T1)
        ok, its = 0, []
        for seed in range(a.convergence_seeds):
            body, drag = T.rough_start(seed)
            f = rj.identify_motion(T.noisy(t, Y, seed), body, free=T.FREE, noise=T.NOISE, drag=drag, segment=seg)
            good = f.converged and f.rms_normalised < 1.1
            ok += good
            its.append(f.iterations)
        out["convergence"][name] = {"converged_to_the_noise": ok, "of": a.convergence_seeds, "iterations": its}
        print(f"{name}: {ok}/{a.convergence_seeds} reach rms residual/noise < 1.1; iterations {its}", flush=True)
    out["coverage_record"] = "4 s"
    z = {k: [] for k in T.TRUE_VALUES}
    cover = {k: 0 for k in T.TRUE_VALUES}
    times = []
    for seed in range(a.seeds):
        t0 = time.perf_counter()
        f = T.fit(seed, t1=4.0)
        times.append(time.perf_counter() - t0)
        for k, v in T.TRUE_VALUES.items():
            lo, hi = f.intervals[k]
            cover[k] += lo <= v <= hi
            z[k].append((f.params[k] - v) / f.std[k])
    out["coverage"] = {k: f"{cover[k]}/{a.seeds}" for k in cover}
    out["mean_square_z"] = {k: float(np.mean(np.square(v))) for k, v in z.items()}
    out["seconds_per_fit"] = float(np.median(times))
    for k in cover:
        print(f"{k}: 95 % interval covers the truth in {cover[k]}/{a.seeds}; mean z^2 {out['mean_square_z'][k]:.2f}")
    print(f"median wall time per fit {out['seconds_per_fit']:.2f} s ({out['machine']})")
    with open(a.out, "w") as fh:
        json.dump(out, fh, indent=2)


if __name__ == "__main__":
    main()
