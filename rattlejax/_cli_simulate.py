"""`rattlejax simulate`: one run, written as CSV + NetCDF and plotted."""

from __future__ import annotations

import pathlib

from ._cli_common import add_body_options, body_from_args, parse_floats


def add_run_options(p) -> None:
    g = p.add_argument_group("initial state and platform")
    g.add_argument("--spin", type=float, default=0.0, help="initial w3 in rad/s (positive = preferred direction of the presets; default 0)")
    g.add_argument("--omega", metavar="W1,W2,W3", help="full initial angular velocity in rad/s (overrides --spin)")
    g.add_argument("--tilt", metavar="U1,U2", default="0.02,0.02", help="initial horizontal components of the vertical u (default the paper's 0.02,0.02)")
    g.add_argument("--accel", type=float, default=0.0, help="base acceleration amplitude in m/s^2 (must be < g; paper: 3; default 0 = fixed platform)")
    g.add_argument("--displacement", type=float, help="base displacement amplitude in m (alternative to --accel)")
    g.add_argument("--freq", type=float, default=19.0, help="base frequency in Hz (default 19)")
    g.add_argument("--drag", choices=("none", "cgs", "mixed", "si"), default="none", help="paper's quadratic drag: none, its table read in cgs units, linear part SI + angular part cgs (mixed), or literally in SI (default none; see docs/paper_errata.md)")
    g.add_argument("--t1", type=float, default=10.0, help="horizon in s (default 10)")
    g.add_argument("--n-save", type=int, default=2001, help="number of saved time points (default 2001)")
    g.add_argument("--rtol", type=float, default=1e-10, help="relative tolerance (default 1e-10)")
    g.add_argument("--atol", type=float, default=1e-12, help="absolute tolerance (default 1e-12)")


def model_and_state(args):
    from ._dissipation import paper_drag
    from ._dynamics import Model
    from ._excitation import Sinusoid
    from ._simulate import upright_state

    body = body_from_args(args)
    base = None
    if args.displacement is not None:
        base = Sinusoid.from_displacement(args.displacement, args.freq)
    elif args.accel:
        base = Sinusoid(args.accel, args.freq)
    if base is not None and not args.freq > 0:
        raise ValueError(f"--freq must be > 0 Hz, got {args.freq!r}")
    drag = None if args.drag == "none" else paper_drag(args.drag)
    omega = parse_floats(args.omega, "--omega", 3, "rad/s") if args.omega else (0.0, 0.0, args.spin)
    y0 = upright_state(tilt=parse_floats(args.tilt, "--tilt", 2), omega=omega)
    return Model(body, base=base, drag=drag), y0


def run(args) -> int:
    from ._simulate import simulate
    from ._timeseries import plot_run, solution_table, write_table

    model, y0 = model_and_state(args)
    sol = simulate(model, y0, args.t1, n_save=args.n_save, rtol=args.rtol, atol=args.atol)
    cols = solution_table(sol, model)
    out = pathlib.Path(args.out)
    amp = 0.0 if model.base is None else float(model.base.accel_amplitude)  # the amplitude actually used
    attrs = {"command": "rattlejax simulate", "preset": args.preset, "accel_amplitude_m_s2": amp, "freq_hz": args.freq, "drag": args.drag}
    files = write_table(cols, out, attrs)
    png = plot_run(cols, out.with_suffix(".png"), title=f"{args.preset}: spin from w3={y0[2]:.3g} rad/s")
    lift = bool((cols["normal_force"] <= 0).any())
    print(f"steps: {int(sol.stats['num_steps'])}; spin at t1 = {cols['spin'][-1]:.4f} rad/s; "
          f"max friction demand {cols['friction_demand'].max():.3g}; lift-off: {'YES (model invalid)' if lift else 'no'}")
    for f in [*files, png]:
        print(f"wrote {f}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("simulate", help="integrate one run and write CSV, NetCDF and a plot",
                       description="Integrate one rattleback run (diffrax) and write its time series (CSV + NetCDF) and a PNG of spin and roll/pitch rates.")
    add_body_options(p)
    add_run_options(p)
    p.add_argument("--out", default="out/simulate", help="output path stem (default out/simulate -> .csv, .nc, .png)")
    p.set_defaults(func=run)
