"""Make the README animations and film strip (docs/figures/) and print the ground-track numbers
of docs/attitude.md.

    .venv/bin/python scripts/animate_readme.py            # GIFs, film strip and numbers (~1 min)
    .venv/bin/python scripts/animate_readme.py --numbers  # numbers only
    .venv/bin/python scripts/animate_readme.py --figures  # figures only
"""

from __future__ import annotations

import argparse
import json
import os

import jax.numpy as jnp

import rattlejax as rj

FIG = os.path.join(os.path.dirname(__file__), "..", "docs", "figures")


def report(name, sol, body):
    rep = rj.ground_track_report(sol, body)
    rep["max_orthonormality_error"] = float(jnp.max(sol.orthonormality_error))
    rep["heading_minus_spin_angle"] = float(sol.heading[-1] - sol.heading[0] - sol.spin_angle[-1])
    print(f"--- {name}")
    print(json.dumps(rep, indent=1))
    return rep


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--numbers", action="store_true", help="only print the ground-track numbers")
    ap.add_argument("--figures", action="store_true", help="only make the figures (skip the 10 s runs)")
    args = ap.parse_args()
    body = rj.PRESETS["paper-I"]
    os.makedirs(FIG, exist_ok=True)

    # 1. The paper's spin reversal (conservative, w = (0, 0, -5) rad/s), 1.5 s shown 10/3x slowed.
    fps, slow, T = 20.0, 10.0 / 3.0, 1.5
    times = rj.frame_times(0.0, T, fps, slow)
    model = rj.Model(body)
    y0 = rj.upright_state(omega=(0.0, 0.0, -5.0))
    sol = rj.simulate_attitude(model, y0, float(times[-1]), n_save=4 * (len(times) - 1) + 1)
    report("spin reversal, paper-I, conservative, 1.5 s", sol, body)
    if not args.numbers:
        out = rj.animate(
            sol,
            body,
            os.path.join(FIG, "spin_reversal.gif"),
            fps=fps,
            slowdown=slow,
            dpi=70,
            title="paper-I spun the wrong way: spin reversal (3.3x slowed)",
        )
        print("wrote", out["path"], out["n_frames"], "frames", os.path.getsize(out["path"]) // 1024, "KiB")
        fs = rj.film_strip(
            sol,
            body,
            os.path.join(FIG, "spin_reversal_filmstrip.png"),
            times=[0.0, 0.15, 0.3, 0.45, 0.6, 0.9, 1.5],
            dpi=110,
            title="paper-I, initial spin -5 rad/s: reversal (conservative model)",
        )
        print("wrote", fs["path"])

    # 2. Spin-up from rest on the platform at resonance (19 Hz, 3 m/s^2), 2 s at 2.5x slowed.
    fps, slow, T = 20.0, 2.5, 2.0
    times = rj.frame_times(0.0, T, fps, slow)
    model = rj.Model(body, rj.Sinusoid(3.0, 19.0))
    sol = rj.simulate_attitude(model, rj.upright_state(), float(times[-1]), n_save=4 * (len(times) - 1) + 1)
    report("spin-up at 19 Hz, 3 m/s^2, paper-I, conservative, 2 s", sol, body)
    if not args.numbers:
        out = rj.animate(
            sol,
            body,
            os.path.join(FIG, "spin_up_resonance.gif"),
            fps=fps,
            slowdown=slow,
            dpi=70,
            title="paper-I on a platform at 19 Hz, 3 m/s^2 (2.5x slowed)",
        )
        print("wrote", out["path"], out["n_frames"], "frames", os.path.getsize(out["path"]) // 1024, "KiB")

    if args.figures:
        return
    # 3. Ground track over the paper's 10 s at resonance, conservative and with the paper's drag.
    for name, drag in (("conservative", None), ("paper drag (cgs reading)", rj.paper_drag("cgs"))):
        model = rj.Model(body, rj.Sinusoid(3.0, 19.0), drag)
        sol = rj.simulate_attitude(model, rj.upright_state(), 10.0, n_save=20001)
        report(f"10 s at 19 Hz, 3 m/s^2, paper-I, {name}", sol, body)
        # convergence of the track: looser tolerance
        loose = rj.simulate_attitude(model, rj.upright_state(), 10.0, n_save=20001, rtol=1e-8, atol=1e-10)
        d = float(jnp.max(jnp.abs(loose.contact_xy(body) - sol.contact_xy(body))))
        print(f"    contact track, rtol 1e-8 vs 1e-10: max difference {d:.3g} m")
    # resonance neighbourhood: how the footprint depends on the frequency
    for f in (17.0, 18.0, 19.0, 20.0, 21.0):
        model = rj.Model(body, rj.Sinusoid(3.0, f))
        sol = rj.simulate_attitude(model, rj.upright_state(), 10.0, n_save=10001)
        rep = rj.ground_track_report(sol, body)
        print(
            f"    f = {f:4.1f} Hz: n(10 s) = {rep['final_spin']:+.3f} rad/s, contact {1e3 * rep['contact_radius']:.2f} mm, "
            f"COM {1e3 * rep['com_radius']:.2f} mm, body {1e3 * rep['footprint_radius']:.2f} mm"
        )


if __name__ == "__main__":
    main()
