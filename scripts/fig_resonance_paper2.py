"""Paper Fig. spinresonance3: spin vs base frequency for paper-II (predicted 3.4 Hz).

The paper does not state the horizon or amplitude for Rattleback-II; we use its
Rattleback-I protocol (3 m/s^2, spin at t = 10 s) and also t = 30 s.

Usage: python scripts/fig_resonance_paper2.py [--out out/figures] [--quick]
"""

import argparse
import json
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import rattlejax as rj


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/figures")
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    body = rj.PRESETS["paper-II"]
    freqs = np.linspace(0.2, 8.0, 64 if a.quick else 256)
    kw = dict(method="fixed-dopri8", steps_per_period=12, chunk_size=256)
    fpred = float(rj.predicted_resonance_hz(body))
    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=120)
    summary = {"predicted_resonance_hz": fpred}
    for t1 in (10.0, 30.0):
        ds = rj.sweep(body, freqs, t1=t1, output=os.path.join(a.out, f"resonance_paper2_t{int(t1)}.nc"), **kw)
        i = int(np.nanargmax(ds.spin.values))
        summary[f"t1={t1:g}"] = dict(
            peak_hz=float(ds.freq[i]),
            peak_spin=float(ds.spin[i]),
            failed=int(ds.failed.sum()),
            invalid=int(ds.invalid.sum()),
        )
        ax.plot(freqs, ds.spin, label=f"spin at t = {t1:g} s")
    ax.axvline(fpred, color="0.5", ls="--", lw=0.8, label=f"predicted {fpred:.2f} Hz")
    ax.axvline(3.4, color="C3", ls=":", lw=0.8, label="paper: 3.4 Hz")
    ax.set_xlabel("base frequency (Hz)")
    ax.set_ylabel("spin n (rad/s)")
    ax.set_title("paper-II, base 3 m/s^2, conservative")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(os.path.join(a.out, "resonance_paper2.png"))
    with open(os.path.join(a.out, "resonance_paper2.json"), "w") as f:
        json.dump(summary, f, indent=2)
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
