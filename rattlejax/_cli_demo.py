"""`rattlejax demo` (what `make run` runs): spin reversal and a short resonance scan of paper-I."""

from __future__ import annotations

import pathlib
import time


def run(args) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    import rattlejax as rj
    from ._timeseries import plot_run, solution_table, write_table

    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    body = rj.PRESETS["paper-I"]
    model = rj.Model(body)
    t = time.perf_counter()
    sol = rj.simulate(model, rj.upright_state(omega=(0.0, 0.0, -5.0)), args.t1, n_save=2001)
    cols = solution_table(sol, model)
    write_table(cols, out / "reversal")
    plot_run(cols, out / "reversal.png", title="paper-I spun at 5 rad/s against its preferred direction (paper Fig. reversal)")
    print(f"spin reversal: n(0) = {cols['spin'][0]:.2f} -> n({args.t1:g} s) = {cols['spin'][-1]:.2f} rad/s "
          f"({time.perf_counter() - t:.1f} s incl. compile); wrote {out / 'reversal.png'}")

    freqs = np.linspace(args.fmin, args.fmax, args.n_freq)
    t = time.perf_counter()
    ds = rj.sweep(body, freqs, accel_amplitude=3.0, t1=args.t1, progress=False)
    spin = np.asarray(ds["spin"].values)
    f_pred = float(rj.predicted_resonance_hz(body))
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(freqs, spin, "o-", ms=3)
    ax.axvline(f_pred, color="C3", ls="--", label=f"predicted 2 f_coupled = {f_pred:.2f} Hz")
    ax.set_xlabel("base frequency (Hz)")
    ax.set_ylabel(f"spin rate at t = {args.t1:g} s (rad/s)")
    ax.set_title("paper-I on a platform vibrating at 3 m/s^2 (conservative)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "resonance.png", dpi=110)
    plt.close(fig)
    np.savetxt(out / "resonance.csv", np.column_stack([freqs, spin]), delimiter=",",
               header="freq [Hz],spin [rad/s]", comments="")
    n_failed = int(np.sum(~np.isfinite(spin)))  # failed sweep lanes carry NaN: report them, never hide them
    if n_failed == len(spin):
        raise RuntimeError(f"all {n_failed} resonance-scan lanes failed")
    k = int(np.nanargmax(spin))
    print(f"resonance scan ({len(freqs)} frequencies, {time.perf_counter() - t:.1f} s): peak {spin[k]:.2f} rad/s "
          f"at {freqs[k]:.2f} Hz (predicted {f_pred:.2f} Hz; paper: ~19 Hz, 11.5 rad/s); "
          f"{n_failed} failed lanes; wrote {out / 'resonance.png'}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("demo", help="spin-reversal and resonance demo of paper-I (what `make run` runs)")
    p.add_argument("--out", default="out", help="output directory (default out)")
    p.add_argument("--fmin", type=float, default=5.0, help="lowest base frequency in Hz (default 5)")
    p.add_argument("--fmax", type=float, default=35.0, help="highest base frequency in Hz (default 35)")
    p.add_argument("--n-freq", type=int, default=31, help="number of frequencies (default 31)")
    p.add_argument("--t1", type=float, default=10.0, help="horizon of both runs in s (default 10, the paper's read-out time)")
    p.set_defaults(func=run)
