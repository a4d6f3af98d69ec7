"""Paper Fig. omega3: angular velocities of paper-I spinning up from rest at resonance (19 Hz).

Usage: python scripts/fig_spinup_omega3.py [--out out/figures] [--freq 19]
"""

import argparse
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import rattlejax as rj


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/figures")
    ap.add_argument("--freq", type=float, default=19.0)
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    m = rj.Model(rj.PRESETS["paper-I"], rj.Sinusoid(3.0, a.freq))
    sol = rj.simulate(m, rj.upright_state(), 10.0, n_save=20001)
    ts, ys = np.asarray(sol.ts), np.asarray(sol.ys)
    np.savetxt(
        os.path.join(a.out, "spinup_omega3.csv"),
        np.column_stack([ts, ys, np.asarray(sol.spin)]),
        delimiter=",",
        header="t_s,w1,w2,w3,u1,u2,u3,spin_rad_s",
        comments="",
    )
    fig, axs = plt.subplots(2, 1, figsize=(6.4, 5.2), dpi=120, sharex=True)
    axs[0].plot(ts, ys[:, 0], lw=0.5, label="w1 (roll)")
    axs[0].plot(ts, ys[:, 1], lw=0.5, label="w2 (pitch)")
    axs[0].set_ylabel("rad/s")
    axs[0].legend(fontsize=8)
    axs[1].plot(ts, ys[:, 2], label="w3")
    axs[1].plot(ts, sol.spin, "--", label="spin n = -w.u")
    axs[1].set_ylabel("rad/s")
    axs[1].set_xlabel("t (s)")
    axs[1].legend(fontsize=8)
    axs[0].set_title(f"paper-I from rest at {a.freq:g} Hz, 3 m/s^2: spin {float(sol.spin[-1]):.2f} rad/s at 10 s")
    fig.tight_layout()
    fig.savefig(os.path.join(a.out, "spinup_omega3.png"))
    print(f"spin at 10 s: {float(sol.spin[-1]):.4f} rad/s")


if __name__ == "__main__":
    main()
