"""`rattlejax simulate`: one run, written as NetCDF or CSV and optionally plotted."""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile

import rattlejax as rj

from . import _common as c


def add_platform_options(g) -> None:
    """--accel / --displacement / --freq / --drag, as simulate and animate share them."""
    c.add_accel_option(g)
    c.add_displacement_option(g)
    c.add_freq_option(g)
    c.add_drag_option(g)


def check_platform(args) -> None:
    c.require(math.isfinite(args.accel) and args.accel >= 0, f"--accel must be >= 0 m/s^2, got {args.accel!r}")
    if args.displacement is not None:
        c.require(
            math.isfinite(args.displacement) and args.displacement >= 0,
            f"--displacement must be >= 0 m, got {args.displacement!r}",
        )
    if args.accel > 0 or args.displacement:
        c.positive(args.freq, "--freq", "Hz")


def base_from_args(args):
    """The platform motion (a `Sinusoid`), or None for a fixed platform."""
    if args.displacement is not None:
        return rj.Sinusoid.from_displacement(args.displacement, args.freq) if args.displacement > 0 else None
    return rj.Sinusoid(args.accel, args.freq) if args.accel > 0 else None


def register(sub) -> None:
    p = sub.add_parser(
        "simulate",
        help="integrate one run and write its time series (NetCDF or CSV), optionally a plot",
        description="Integrate one rattleback run (diffrax) and write its time series: t, w1..w3, u1..u3, "
        "spin, energy, normal force, friction demand. SI units, Hz.",
    )
    c.add_body_options(p)
    g = p.add_argument_group("initial state and platform")
    c.add_state_options(g)
    add_platform_options(g)
    g.add_argument("--t1", type=float, default=10.0, help="horizon in s (default %(default)s)")
    g.add_argument("--n-save", type=int, default=2001, help="number of saved time points (default %(default)s)")
    g.add_argument("--rtol", type=float, default=1e-10, help="relative tolerance (default %(default)s)")
    g.add_argument("--atol", type=float, default=1e-12, help="absolute tolerance (default %(default)s)")
    c.add_out_option(p, "time series file: .nc (NetCDF) or .csv", "out/simulate-<hash>.nc")
    p.add_argument("--plot", metavar="PNG", help="also plot spin and roll/pitch rates against time to this PNG")
    c.add_json_option(p)
    p.set_defaults(func=run)


def run(args) -> int:
    with c.json_output(args) as emit:
        return _run(args, emit)


def _run(args, emit) -> int:
    c.check_body_args(args)
    tilt, omega = c.state_from_args(args)
    check_platform(args)
    c.positive(args.t1, "--t1", "s")
    c.at_least(args.n_save, 2, "--n-save")
    c.positive(args.rtol, "--rtol")
    c.positive(args.atol, "--atol")
    out = c.out_path("simulate", args, (".nc", ".csv"))
    if args.plot:
        c.require(args.plot.lower().endswith(".png"), f"--plot must end in .png, got {args.plot!r}")
    label = c.body_label(args)

    body = c.body_from_args(args)
    model = rj.Model(body, base=base_from_args(args), drag=c.drag_from_args(args))
    y0 = rj.upright_state(tilt=tilt, omega=omega)
    sol = rj.simulate(model, y0, args.t1, n_save=args.n_save, rtol=args.rtol, atol=args.atol)
    cols = rj.solution_table(sol, model)
    amp = 0.0 if model.base is None else float(model.base.accel_amplitude)  # pyright: ignore[reportAttributeAccessIssue]  # a Sinusoid here
    attrs = {
        "command": "rattlejax simulate",
        "body": label,
        "accel_amplitude_m_s2": amp,
        "freq_hz": args.freq if model.base is not None else 0.0,
        "drag": args.drag,
        "solver": f"adaptive Dopri8 (diffrax PID controller), rtol {args.rtol:g}, atol {args.atol:g}",
        "rtol": float(args.rtol),
        "atol": float(args.atol),
        "t1": float(args.t1),
        "initial_state": json.dumps([float(x) for x in y0.tolist()]),
    }
    c.make_parent(out)
    with tempfile.TemporaryDirectory(dir=os.path.dirname(os.path.abspath(out))) as tmp:
        written = rj.write_solution_table(cols, os.path.join(tmp, "run"), attrs)
        ext = os.path.splitext(out)[1].lower()
        shutil.move(os.fspath(next(f for f in written if os.fspath(f).endswith(ext))), out)
    forcing = f"{amp:g} m/s^2 at {args.freq:g} Hz" if model.base is not None else "fixed platform"
    title = f"{label}, {forcing}, drag {args.drag}: spin from w3 = {float(y0[2]):.3g} rad/s"
    lift = bool((cols["normal_force"] <= 0).any())
    print(
        f"steps: {int(sol.stats['num_steps'])}; spin at t1 = {cols['spin'][-1]:.4f} rad/s; "
        f"max friction demand {cols['friction_demand'].max():.3g}; lift-off: {'YES (model invalid)' if lift else 'no'}"
    )
    print(f"wrote {out}")
    plot = None
    if args.plot:
        plot = str(rj.plot_solution_table(cols, args.plot, title=title))
        print(f"wrote {plot}")
    emit(
        {
            "out": out,
            "plot": plot,
            "body": label,
            "t1": float(args.t1),
            "steps": int(sol.stats["num_steps"]),
            "spin_t1": float(cols["spin"][-1]),
            "max_friction_demand": c.finite_or_none(cols["friction_demand"].max()),
            "lift_off": lift,
        }
    )
    return 0
