"""`rattlejax demo` (what `make run` runs): spin reversal and a short resonance scan of paper-I."""

from __future__ import annotations

import os
import time

import rattlejax as rj

from . import _common as c


def register(sub) -> None:
    p = sub.add_parser(
        "demo",
        help="spin-reversal and resonance demo of paper-I (what `make run` runs)",
        description="Two runs of paper-I: a spin reversal on a fixed platform and a resonance "
        "scan at 3 m/s^2 (conservative). Writes reversal.{csv,nc,png} and "
        "resonance.{csv,png} into the --out folder.",
    )
    p.add_argument(
        "--out",
        metavar="DIR",
        default=c.OUT_DIR,
        help="output FOLDER (the one command whose --out is a folder; default %(default)s)",
    )
    p.add_argument("--fmin", type=float, default=5.0, help="lowest platform frequency in Hz (default %(default)s)")
    p.add_argument("--fmax", type=float, default=35.0, help="highest platform frequency in Hz (default %(default)s)")
    c.add_n_freq_option(p, 31)
    c.add_quiet_option(p)
    c.add_json_option(p)
    p.add_argument(
        "--t1",
        type=float,
        default=10.0,
        help="horizon of both runs in s (default %(default)s, the paper's read-out time)",
    )
    p.set_defaults(func=run, datasets=True)


def run(args) -> int:
    with c.json_output(args) as emit:
        return _run(args, emit)


def _run(args, emit) -> int:
    c.require(args.n_freq >= 1, f"--n-freq must be >= 1, got {args.n_freq}")
    c.positive(args.fmin, "--fmin", "Hz")
    c.require(args.fmax >= args.fmin, f"need --fmin <= --fmax (Hz), got {args.fmin}, {args.fmax}")
    c.positive(args.t1, "--t1", "s")
    c.require(not os.path.isfile(args.out), f"--out must be a folder for demo, {args.out!r} is a file")
    c.check_writable(os.path.join(args.out, "resonance.png"))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    os.makedirs(args.out, exist_ok=True)
    out = args.out
    body = rj.PRESETS["paper-I"]
    model = rj.Model(body)
    t = time.perf_counter()
    with c.phase(args, f"demo 1/2: a spin reversal on a fixed platform, {args.t1:g} s (compiling on a first run)"):
        sol = rj.simulate(model, rj.upright_state(omega=(0.0, 0.0, -5.0)), args.t1, n_save=2001)
    cols = rj.solution_table(sol, model)
    rj.write_solution_table(cols, os.path.join(out, "reversal"), {"command": "rattlejax demo", "body": "paper-I"})
    rj.plot_solution_table(
        cols,
        os.path.join(out, "reversal.png"),
        title="paper-I on a fixed platform, spun at 5 rad/s against its preferred direction",
    )
    print(
        f"spin reversal: n(0) = {cols['spin'][0]:.2f} -> n({args.t1:g} s) = {cols['spin'][-1]:.2f} rad/s "
        f"({time.perf_counter() - t:.1f} s incl. compile); wrote {os.path.join(out, 'reversal.png')}"
    )

    freqs = np.linspace(args.fmin, args.fmax, args.n_freq)
    t = time.perf_counter()
    with c.phase(args, f"demo 2/2: a sweep of {freqs.size} platform frequencies, {args.t1:g} s each"):
        ds = rj.sweep(body, freqs, accel_amplitude=c.DEFAULT_ACCEL, t1=args.t1, progress=not args.quiet)
    spin = np.asarray(ds["spin"].values)
    f_pred = float(rj.predicted_resonance_hz(body))
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(freqs, spin, "o-", ms=3)
    ax.axvline(f_pred, color="C3", ls="--", label=f"predicted 2 f_coupled = {f_pred:.2f} Hz")
    ax.set_xlabel("platform frequency (Hz)")
    ax.set_ylabel(f"spin rate at t = {args.t1:g} s (rad/s)")
    ax.set_title(f"paper-I, {c.DEFAULT_ACCEL:g} m/s^2, conservative, t1 = {args.t1:g} s")
    ax.legend()
    fig.tight_layout()
    fig.savefig(os.path.join(out, "resonance.png"), dpi=110)
    plt.close(fig)
    np.savetxt(
        os.path.join(out, "resonance.csv"),
        np.column_stack([freqs, spin]),
        delimiter=",",
        header="freq [Hz],spin [rad/s]",
        comments="",
    )
    n_failed = int(np.sum(~np.isfinite(spin)))  # failed sweep lanes carry NaN: report them, never hide them
    dt = time.perf_counter() - t
    if n_failed == len(spin):
        print(
            f"resonance scan ({len(freqs)} frequencies, {dt:.1f} s): all {n_failed} lanes failed; "
            f"wrote {os.path.join(out, 'resonance.png')}"
        )
        emit({"out": out, "wrote": sorted(os.listdir(out)), "resonance": None, "failed_lanes": n_failed})
        return 0
    k = int(np.nanargmax(spin))
    print(
        f"resonance scan ({len(freqs)} frequencies, {dt:.1f} s): peak {spin[k]:.2f} rad/s "
        f"at {freqs[k]:.2f} Hz (predicted {f_pred:.2f} Hz; paper: ~19 Hz, 11.5 rad/s); "
        f"{n_failed} failed lanes; wrote {os.path.join(out, 'resonance.png')}"
    )
    emit(
        {
            "out": out,
            "wrote": sorted(os.listdir(out)),
            "reversal": {"spin_t0": float(cols["spin"][0]), "spin_t1": float(cols["spin"][-1])},
            "resonance": {"peak_spin": float(spin[k]), "peak_freq_hz": float(freqs[k]), "predicted_hz": f_pred},
            "failed_lanes": n_failed,
        }
    )
    return 0
