"""Verification of the per-lane error estimate (docs/accuracy.md): estimated against actual error.

For three bodies that are not presets and paper-I, near each body's predicted resonance
(8 frequencies at 0.8-1.06 x `predicted_resonance_hz`), at 1, 3 and 6 m/s^2 and horizons of
10 and 20 s, runs `rattlejax.sweep(tol=T)` for T = 1e-4, 1e-6, 1e-8 and compares every lane
with an adaptive Dopri8 reference at rtol 1e-12. A lane counts as *verifiable* where the
rtol 1e-13 reference agrees with the rtol 1e-12 one to T/10. Reports, per body and tolerance:
lanes, lanes that met tol, sensitive lanes, lanes not met, refined lanes, the worst actual
error over tol among the verifiable lanes that met tol, and how many verifiable lanes missed
tol while claiming it (must be 0); also every verifiable-reference lane that was not flagged
sensitive although the references disagree (must be 0).

Also draws `docs/figures/accuracy_resonance.png`: a resonance curve of a non-preset body at
3 m/s^2 with the estimated errors as bars, the sensitive lanes marked, and the finite-time
Lyapunov exponent across frequency.

Usage: `python benchmarks/accuracy.py [--quick] [--out DIR]` (writes accuracy.md/json there,
default this folder).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
if HERE not in sys.path:
    sys.path.insert(0, HERE)

from cluster_scaling import cpu_model  # noqa: E402 - a sibling script

BODIES = {
    "solid_ellipsoid(0.05, (0.06, 0.012, 0.008), 0.15, 0.002)": ("solid", (0.05, (0.06, 0.012, 0.008), 0.15, 0.002)),
    "solid_ellipsoid(0.02, (0.04, 0.015, 0.01), 0.3, -0.002)": ("solid", (0.02, (0.04, 0.015, 0.01), 0.3, -0.002)),
    "Rattleback(0.1, (0.08, 0.02, 0.012), (1.3e-5, 1.2e-4, 1.3e-4), 0.08, 0.003)": (
        "plain",
        (0.1, (0.08, 0.02, 0.012), (1.3e-5, 1.2e-4, 1.3e-4), 0.08, 0.003),
    ),
    "paper-I": ("preset", "paper-I"),
}
TOLS = (1e-4, 1e-6, 1e-8)


def make_body(kind, args):
    import rattlejax as rj

    if kind == "solid":
        return rj.Rattleback.solid_ellipsoid(*args)
    if kind == "plain":
        return rj.Rattleback(*args)
    return rj.PRESETS[args]


def verify(quick: bool):
    import rattlejax as rj

    amps = (1.0, 3.0) if quick else (1.0, 3.0, 6.0)
    horizons = (10.0,) if quick else (10.0, 20.0)
    n_f = 4 if quick else 8
    rows = []
    for label, (kind, args) in BODIES.items():
        body = make_body(kind, args)
        f = float(rj.predicted_resonance_hz(body)) * np.linspace(0.8, 1.06, n_f)
        F = np.tile(f, len(amps))
        A = np.repeat(amps, n_f)
        per_tol = {
            T: dict(lanes=0, met=0, sensitive=0, not_met=0, refined=0, worst=0.0, false_met=0, unflagged=0)
            for T in TOLS
        }
        for t1 in horizons:
            kw = dict(accel_amplitude=A, t1=t1, progress=False)
            ref_kw = dict(method="dopri8", max_steps=800_000, **kw)
            r12 = rj.sweep(body, F, rtol=1e-12, atol=1e-14, **ref_kw).spin.values
            r13 = rj.sweep(body, F, rtol=1e-13, atol=1e-15, **ref_kw).spin.values
            for T in TOLS:
                ds = rj.sweep(body, F, tol=T, **kw)
                err = np.abs(ds.spin.values - r12)
                ok_ref = np.abs(r12 - r13) < T / 10
                met = ds.tol_met.values
                sens = ds.sensitive.values
                s = per_tol[T]
                s["lanes"] += F.size
                s["met"] += int(met.sum())
                s["sensitive"] += int(sens.sum())
                s["not_met"] += int((~met & ~sens).sum())
                s["refined"] += int((ds.refinements.values > 0).sum())
                m = met & ok_ref
                if m.any():
                    s["worst"] = max(s["worst"], float((err[m] / T).max()))
                s["false_met"] += int((m & (err > T)).sum())
                s["unflagged"] += int((~ok_ref & ~sens).sum())
        for T, s in per_tol.items():
            rows.append(dict(body=label, tol=T, **s))
            print(label, T, s, flush=True)
    return rows, dict(amplitudes=amps, horizons=horizons, n_freq=n_f)


def figure(path: str, quick: bool):
    import matplotlib.pyplot as plt

    import rattlejax as rj

    kind, args = BODIES["solid_ellipsoid(0.05, (0.06, 0.012, 0.008), 0.15, 0.002)"]
    body = make_body(kind, args)
    fr = float(rj.predicted_resonance_hz(body))
    f = fr * np.linspace(0.7, 1.2, 16 if quick else 64)
    ds = rj.sweep(body, f, accel_amplitude=3.0, t1=10.0, tol=1e-6, lyapunov=True, progress=False)
    sens = ds.sensitive.values
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True, constrained_layout=True)
    ok = ~sens
    ax1.errorbar(
        f[ok], ds.spin.values[ok], yerr=ds.spin_error.values[ok], fmt="o", ms=3, label="tol met (error bar: spin_error)"
    )
    ax1.plot(f[sens], ds.spin.values[sens], "x", color="C3", label="sensitive: spin at t1 not computable to tol")
    ax1.set_ylabel("spin at t1 = 10 s (rad/s)")
    ax1.axvline(fr, color="0.6", lw=0.8, ls="--")
    ax1.legend(fontsize=8)
    ax1.set_title("solid ellipsoid (0.05 kg; 60, 12, 8 mm; delta 0.15; h 2 mm), 3 m/s^2, tol 1e-6 rad/s", fontsize=9)
    ax2.plot(f, ds.lyapunov.values, "o-", ms=3)
    ax2.axhline(np.log(1e-6 / rj._accuracy.SENSITIVE_DELTA) / 10.0, color="C3", lw=0.8, ls=":", label="sensitive above")
    ax2.set_ylabel("finite-time Lyapunov exponent (1/s)")
    ax2.set_xlabel("base frequency (Hz); dashed: predicted resonance")
    ax2.legend(fontsize=8)
    fig.savefig(path, dpi=110)
    return dict(n_freq=int(f.size), sensitive=int(sens.sum()), met=int(ds.tol_met.sum()))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="fewer regimes and frequencies (a smoke run)")
    p.add_argument("--out", default=HERE)
    p.add_argument("--figure", default=os.path.join(HERE, "..", "docs", "figures", "accuracy_resonance.png"))
    a = p.parse_args(argv)
    import jax

    jax.config.update("jax_enable_x64", True)
    t0 = time.perf_counter()
    rows, setup = verify(a.quick)
    fig = figure(a.figure, a.quick)
    machine = f"{os.cpu_count()} cores, {cpu_model()}"
    lines = [
        f"Machine: {machine}. Run time {time.perf_counter() - t0:.0f} s.",
        f"Regimes: accelerations {setup['amplitudes']} m/s^2, horizons {setup['horizons']} s, "
        f"{setup['n_freq']} frequencies at 0.8-1.06 x predicted resonance, per body.",
        "",
        "| body | tol | lanes | met | sensitive | not met | refined | worst error/tol (met, verifiable) | "
        "claimed but missed | references disagree, not flagged |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| `{r['body']}` | {r['tol']:g} | {r['lanes']} | {r['met']} | {r['sensitive']} | {r['not_met']} | "
            f"{r['refined']} | {r['worst']:.2g} | {r['false_met']} | {r['unflagged']} |"
        )
    text = "\n".join(lines) + "\n"
    print(text)
    with open(os.path.join(a.out, "accuracy.md"), "w") as fh:
        fh.write(text)
    with open(os.path.join(a.out, "accuracy.json"), "w") as fh:
        json.dump(dict(machine=machine, setup=setup, rows=rows, figure=fig), fh, indent=1)


if __name__ == "__main__":
    main()
