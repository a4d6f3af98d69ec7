"""Paper Figs. spinresonance1 and spinresonance2: spin at t = 10 s vs base frequency, paper-I,
3 m/s^2, conservative and with the paper's drag (cgs reading; the si reading is reported).

Usage: python scripts/fig_resonance_paper1.py [--out out/figures] [--nfreq 1024] [--quick]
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
    ap.add_argument("--nfreq", type=int, default=1024)
    ap.add_argument("--quick", action="store_true", help="64 frequencies")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    n = 64 if a.quick else a.nfreq
    body = rj.PRESETS["paper-I"]
    freqs = np.linspace(0.5, 38.0, n)
    kw = dict(method="fixed-dopri8", steps_per_period=12, chunk_size=256)
    cons = rj.sweep(body, freqs, output=os.path.join(a.out, "resonance_paper1_conservative.nc"), **kw)
    drag = rj.sweep(
        body, freqs, drag=rj.paper_drag("cgs"), output=os.path.join(a.out, "resonance_paper1_drag_cgs.nc"), **kw
    )
    # the literal SI table is stiff (drag time scale ~1e-4 s): explicit fixed steps blow up there
    # (flagged as failed, status 10), so this reading uses the adaptive solver
    si = rj.sweep(
        body,
        freqs[:: max(1, n // 16)],
        drag=rj.paper_drag("si"),
        method="dopri8",
        max_steps=2_000_000,
        chunk_size=16,
        progress=False,
    )
    fpred = float(rj.predicted_resonance_hz(body))
    summary = {}
    for name, ds in (("conservative", cons), ("drag_cgs", drag), ("drag_si", si)):
        i = int(np.nanargmax(ds.spin.values))
        summary[name] = dict(
            peak_hz=float(ds.freq[i]),
            peak_spin=float(ds.spin[i]),
            failed=int(ds.failed.sum()),
            invalid=int(ds.invalid.sum()),
            max_abs_spin=float(np.nanmax(np.abs(ds.spin.values))),
        )
    summary["predicted_resonance_hz"] = fpred
    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=120)
    ax.plot(freqs, cons.spin, label="conservative (Fig. spinresonance1)")
    ax.plot(freqs, drag.spin, label="paper drag, cgs reading (Fig. spinresonance2)")
    ax.axvline(fpred, color="0.5", ls="--", lw=0.8, label=f"predicted 2 f_coupled = {fpred:.2f} Hz")
    ax.axvline(19.0, color="C3", ls=":", lw=0.8, label="paper: ~19 Hz, 11.5 rad/s")
    ax.set_xlabel("base frequency (Hz)")
    ax.set_ylabel("spin n at t = 10 s (rad/s)")
    ax.set_title("paper-I, base 3 m/s^2")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(os.path.join(a.out, "resonance_paper1.png"))
    with open(os.path.join(a.out, "resonance_paper1.json"), "w") as f:
        json.dump(summary, f, indent=2)
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
