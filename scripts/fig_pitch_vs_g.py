"""Paper Fig. pitchAndg: pitch angle and scaled apparent gravity at resonance (2:1 phase lock).

The pitch angle is read as u1 (the vertical's component along the long axis b1, ~ the
tilt of b1 in rad for small angles). We report the ratio of the dominant pitch frequency
to the base frequency (paper: 1/2) over an early window, while the spin builds up.

Usage: python scripts/fig_pitch_vs_g.py [--out out/figures] [--freq 19]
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
    ap.add_argument("--freq", type=float, default=19.0)
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    m = rj.Model(rj.PRESETS["paper-I"], rj.Sinusoid(3.0, a.freq))
    ts = np.linspace(0.0, 4.0, 16001)
    sol = rj.simulate(m, rj.upright_state(), 4.0, ts=ts)
    pitch = np.asarray(sol.ys[:, 3])
    gapp = 9.81 + 3.0 * np.cos(2 * np.pi * a.freq * ts)
    # dominant frequency of the pitch over the first 2 s (the spin-up)
    sel = ts <= 2.0
    p = pitch[sel] - pitch[sel].mean()
    spec = np.abs(np.fft.rfft(p * np.hanning(p.size)))
    fr = np.fft.rfftfreq(p.size, ts[1] - ts[0])
    f_pitch = float(fr[np.argmax(spec[1:]) + 1])
    win = (ts >= 0.5) & (ts <= 0.8)
    scale = np.max(np.abs(pitch[win]))
    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=120)
    ax.plot(ts[win], pitch[win], label="pitch angle u1 (rad)")
    ax.plot(ts[win], scale * (gapp[win] - 9.81) / 3.0, "--", label="scaled apparent gravity (g_app - g)/A")
    ax.set_xlabel("t (s)")
    ax.set_title(f"paper-I at {a.freq:g} Hz: pitch at {f_pitch:.2f} Hz = {f_pitch / a.freq:.3f} x base")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(os.path.join(a.out, "pitch_vs_g.png"))
    np.savetxt(
        os.path.join(a.out, "pitch_vs_g.csv"),
        np.column_stack([ts, pitch, gapp]),
        delimiter=",",
        header="t_s,u1_pitch_rad,g_app_m_s2",
        comments="",
    )
    res = dict(base_hz=a.freq, pitch_hz=f_pitch, ratio=f_pitch / a.freq)
    with open(os.path.join(a.out, "pitch_vs_g.json"), "w") as f:
        json.dump(res, f, indent=2)
    print(res)


if __name__ == "__main__":
    main()
