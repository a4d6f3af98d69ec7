"""Paper-I past g: window-mean spin and flight fraction vs base frequency at platform
accelerations from 3 to 20 m/s^2, with Coulomb contact (slip, flight, impacts) and the
paper's drag (cgs reading).

Usage: python scripts/fig_contact_resonance.py [--out out/figures] [--quick]

About 15 minutes of one core's time (48 lanes of 5 s, each with its error-estimate companion).
"""

import argparse
import json
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import rattlejax as rj

AMPLITUDES = (3.0, 6.0, 9.0, 12.0, 15.0, 20.0)  # m/s^2
FREQS = (10.0, 13.0, 15.0, 16.5, 17.5, 18.5, 20.0, 23.0)  # Hz
MU, RESTITUTION = 0.5, 0.0
T1, WINDOW = 5.0, (2.0, 5.0)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/figures")
    ap.add_argument("--quick", action="store_true", help="three amplitudes, four frequencies, 2 s")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    amps = AMPLITUDES[::2] if a.quick else AMPLITUDES
    freqs = np.asarray(FREQS[::2] if a.quick else FREQS)
    t1, window = (2.0, (1.0, 2.0)) if a.quick else (T1, WINDOW)
    body = rj.PRESETS["paper-I"]
    contact = rj.CoulombContact(MU, RESTITUTION)
    runs = {}
    for A in amps:
        runs[A] = rj.sweep(
            body,
            freqs,
            accel_amplitude=A,
            t1=t1,
            window=window,
            drag=rj.paper_drag("cgs"),
            contact=contact,
            rtol=1e-7,
            atol=1e-9,
            progress=False,
            executor=None,  # one process: one compile
        )
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(6.4, 6.4), dpi=120, sharex=True)
    colors = plt.cm.viridis(np.linspace(0, 0.9, len(amps)))
    summary = {}
    for c, A in zip(colors, amps):
        ds = runs[A]
        sens = ds.sensitive.values
        label = f"A = {A:g} m/s$^2$ ({A / 9.81:.2f} g)"
        ax1.plot(freqs, ds.spin, "-", color=c, label=label)
        ax1.plot(freqs[~sens], ds.spin.values[~sens], "o", color=c, ms=4)
        ax1.plot(freqs[sens], ds.spin.values[sens], "o", mfc="none", color=c, ms=6)
        ax2.plot(freqs, ds.fraction_flight, "o-", color=c, ms=4)
        summary[str(A)] = dict(
            spin=ds.spin.values.tolist(),
            spin_error=ds.spin_error.values.tolist(),
            sensitive=sens.tolist(),
            fraction_flight=ds.fraction_flight.values.tolist(),
            fraction_slipping=ds.fraction_slipping.values.tolist(),
            impacts=ds.impacts.values.tolist(),
            failed=ds.failed.values.tolist(),
            num_steps=ds.num_steps.values.tolist(),
        )
    ax1.set_ylabel(f"mean spin over {window[0]:g}-{window[1]:g} s (rad/s)")
    ax1.set_title(f"paper-I, Coulomb contact mu = {MU:g}, e = {RESTITUTION:g}, paper drag (cgs)", fontsize=9)
    ax1.legend(fontsize=7)
    ax1.axhline(0, color="0.7", lw=0.5)
    ax2.set_ylabel("fraction of time in flight")
    ax2.set_xlabel("base frequency (Hz)")
    fig.text(0.01, 0.005, "hollow: sensitive lane (mode sequence depends on the tolerance)", fontsize=7)
    fig.tight_layout()
    fig.savefig(os.path.join(a.out, "contact_resonance.png"))
    with open(os.path.join(a.out, "contact_resonance.json"), "w") as f:
        json.dump(dict(freqs=freqs.tolist(), mu=MU, restitution=RESTITUTION, t1=t1, window=window, runs=summary), f)
    print(json.dumps({k: [round(x, 2) for x in v["spin"]] for k, v in summary.items()}))


if __name__ == "__main__":
    main()
