"""`rattlejax harvest`: microwatts a rattleback harvester delivers on a vibrating machine, and with which load."""

from __future__ import annotations

import sys

import rattlejax as rj

from . import _common as c


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "harvest",
        help="mean electrical power of a rattleback harvester, optimal load, power maps",
        description=(
            "Mean power c_e <n^2> (W) delivered to an electromagnetic load on the spin, from the paper's "
            "initial condition, platform a(t) = A cos(2 pi f t). Without --load, searches the optimal load."
        ),
    )
    c.add_body_options(p)
    g = p.add_argument_group("platform and load")
    c.add_freq_option(g, many=True)
    c.add_accel_option(g, many=True)
    c.add_vibration_options(g)
    c.add_drag_option(g)
    g.add_argument(
        "--load",
        help="load coefficient c_e in N m s (comma list for a map); default: the load of a --body "
        "written by `rattlejax design --objective power`, else search the optimum",
    )
    c.add_load_bounds_option(g, "the bracket of the optimal-load search")
    c.deprecated_alias(g, "--bounds", new="--load-bounds", dest="load_bounds")
    g.add_argument("--n-grid", type=int, default=13, help="load search: loads per round (default %(default)s)")
    g.add_argument("--n-refine", type=int, default=2, help="load search: refinement rounds (default %(default)s)")
    g.add_argument(
        "--load-fraction",
        type=float,
        default=1.0,
        help="R_L/(R_L+R_coil), share of c_e n^2 reaching the load (default %(default)s)",
    )
    g.add_argument("--t1", type=float, default=60.0, help="run length in s (default %(default)s)")
    g.add_argument(
        "--t-avg", type=float, default=40.0, help="averaging window [t1 - t_avg, t1] in s (default %(default)s)"
    )
    c.add_out_option(p, "write the result grid to this file: .nc (NetCDF) or .csv", None)
    c.add_quiet_option(p)
    c.add_json_option(p)
    p.add_argument(
        "--plot", metavar="PNG", help="also write a heat map (two swept axes) or power-vs-load plot to this PNG"
    )
    p.set_defaults(func=run, datasets=True)


def plot_map(ds, path, var="power"):
    """Heat map of `var` (W, shown in uW) over the two swept dims of a `harvest_dataset`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    da = ds[var].squeeze(drop=True) * 1e6
    fig, ax = plt.subplots(figsize=(6, 4))
    if da.ndim == 2:
        y, x = da.dims[1], da.dims[0]
        m = ax.pcolormesh(ds[x], ds[y], da.transpose(y, x), shading="nearest")
        if y == "load":
            ax.set_yscale("log")
        ax.set_xlabel(f"{x} ({ds[x].attrs.get('units', '')})")
        ax.set_ylabel(f"{y} ({ds[y].attrs.get('units', '')})")
        fig.colorbar(m, ax=ax, label="mean power (uW)")
    else:
        d = da.dims[0] if da.ndim else "load"
        ax.plot(ds[d], da, "o-")
        if d == "load":
            ax.set_xscale("log")
        ax.set_xlabel(f"{d} ({ds[d].attrs.get('units', '')})")
        ax.set_ylabel("mean power (uW)")
    ax.set_title(f"harvested power, window [{ds.attrs['t1'] - ds.attrs['t_avg']:g}, {ds.attrs['t1']:g}] s")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _design_load(path):
    """The load a `rattlejax design --objective power` file holds (N m s), or None."""
    import json

    try:
        with open(path, encoding="utf-8") as f:
            d = json.load(f)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None  # load_body reports what is wrong with the file
    load = d.get("load") if isinstance(d, dict) else None
    return float(load) if isinstance(load, (int, float)) else None


def run_vibration(args, emit) -> int:
    """--vibration: the power on a measured record, at --load or the load of a designed harvester."""
    import numpy as np
    import xarray as xr

    if args.load is not None:
        loads = np.asarray(c.parse_floats(args.load, "--load", unit="N m s"))
    else:
        load = _design_load(args.body) if args.body else None
        c.require(
            load is not None,
            "--vibration needs --load (N m s), or a --body written by "
            "`rattlejax design --objective power` (it holds the designed load)",
        )
        loads = np.asarray([load])
    c.require(bool(np.all(loads >= 0)), f"--load must be >= 0 N m s, got {args.load!r}")
    c.positive(args.t1, "--t1", "s")
    c.require(0 < args.t_avg <= args.t1, f"--t-avg must be in (0, --t1 = {args.t1:g}] s, got {args.t_avg!r}")
    if args.out:
        c.out_path("harvest", args, (".nc", ".csv"))
    base = c.vibration_from_args(args)
    body = c.body_from_args(args)
    drag = c.drag_from_args(args)
    dur = float(base.duration)
    print(
        f"body {c.body_label(args)}: mass {float(body.mass) * 1e3:.4g} g, semi-axes "
        f"{np.round(np.asarray(body.semi_axes) * 1e3, 3).tolist()} mm"
    )
    print(
        f"vibration {args.vibration}: {dur:g} s, peak {float(base.peak_accel()):.3g} m/s^2"
        + (", repeated" if args.periodic else "")
    )
    if not args.periodic and args.t1 > dur:
        print(
            f"rattlejax: warning: --t1 {args.t1:g} s is longer than the record ({dur:g} s): the platform rests after it "
            "(--periodic repeats it)",
            file=sys.stderr,
        )
    with c.phase(args, f"harvest: {loads.size} load(s) over {args.t1:g} s of the record"):
        res = rj.harvest(
            body, base, load=loads, t1=args.t1, t_avg=args.t_avg, load_fraction=args.load_fraction, drag=drag
        )
    print(f"window [{args.t1 - args.t_avg:g}, {args.t1:g}] s (rattlejax.harvest, dopri8)")
    print(f"{'c_e (N m s)':>12} {'P (uW)':>10} {'n_rms (rad/s)':>14} {'eff':>6} ok")
    for k in range(loads.size):
        print(
            f"{loads[k]:12.4g} {float(res.power[k]) * 1e6:10.4g} {float(res.mean_spin[k]):14.4g} "
            f"{float(res.efficiency[k]):6.3f} {bool(res.ok[k])}"
        )
    if args.out:
        ds = xr.Dataset(
            {
                k: (("load",), np.asarray(getattr(res, k)))
                for k in ("power", "absorbed_power", "injected_power", "mean_spin", "efficiency", "status")
            },
            coords={"load": loads},
            attrs={
                "t1": args.t1,
                "t_avg": args.t_avg,
                "vibration": args.vibration,
                "periodic": int(args.periodic),
                "body": c.body_label(args),
            },
        )
        from .. import _io
        from .._harvest import describe_variables

        describe_variables(ds)  # the long names and units of harvest_dataset's variables
        c.make_parent(args.out)
        if args.out.lower().endswith(".csv"):
            _io.write_csv(ds, args.out)
        else:
            _io.describe_file(
                ds, title="rattlejax harvester on a recorded vibration: power per load", source="rattlejax harvest"
            )
            _io.write_netcdf(ds, args.out)
        print(f"wrote {args.out}")
    emit(
        {
            "body": c.body_label(args),
            "vibration": args.vibration,
            "window_s": [args.t1 - args.t_avg, args.t1],
            "load": c.json_list(loads),
            "power_w": c.json_list(res.power),
            "mean_spin": c.json_list(res.mean_spin),
            "efficiency": c.json_list(res.efficiency),
            "ok": [bool(x) for x in np.asarray(res.ok)],
            "out": args.out,
        }
    )
    return 0


def run(args) -> int:
    with c.json_output(args) as emit:
        return _run(args, emit)


def _run(args, emit) -> int:
    import numpy as np

    c.check_body_args(args)
    if args.vibration:
        c.require(not args.plot, "--plot draws maps over --freq/--accel; it does not apply to --vibration")
        return run_vibration(args, emit)
    if args.load is None and args.body and _design_load(args.body) is not None:
        args.load = repr(_design_load(args.body))  # a designed harvester: its own load
        print(f"load c_e = {args.load} N m s from {args.body}")
    freqs = np.asarray(c.parse_floats(args.freq, "--freq", unit="Hz"))
    amps = np.asarray(c.parse_floats(args.accel, "--accel", unit="m/s^2"))
    loads = np.asarray(c.parse_floats(args.load, "--load", unit="N m s")) if args.load is not None else None
    lo, hi = c.parse_floats(args.load_bounds, "--load-bounds", 2, "N m s (lo,hi)")
    if loads is None:
        c.require(
            freqs.size == 1 and amps.size == 1,
            "the optimal-load search takes one --freq and one --accel; give --load for a map",
        )
    if args.out:
        c.out_path("harvest", args, (".nc", ".csv"))
    if args.plot:
        c.require(args.plot.lower().endswith(".png"), f"--plot must end in .png, got {args.plot!r}")
    body = c.body_from_args(args)
    drag = c.drag_from_args(args)
    print(
        f"body {c.body_label(args)}: mass {float(body.mass) * 1e3:.4g} g, semi-axes "
        f"{np.round(np.asarray(body.semi_axes) * 1e3, 3).tolist()} mm"
    )
    opt = None
    if loads is None:
        with c.phase(
            args,
            f"optimal load at {freqs[0]:g} Hz, {amps[0]:g} m/s^2: {args.n_grid} loads, then {args.n_refine} "
            f"refinements, {args.t1:g} s each (compiling on a first run)",
        ):
            opt = rj.optimal_load(
                body,
                float(freqs[0]),
                accel_amplitude=float(amps[0]),
                t1=args.t1,
                t_avg=args.t_avg,
                bounds=(lo, hi),
                load_fraction=args.load_fraction,
                drag=drag,
                n_grid=args.n_grid,
                n_refine=args.n_refine,
            )
        print(f"platform {freqs[0]:g} Hz, {amps[0]:g} m/s^2, window [{args.t1 - args.t_avg:g}, {args.t1:g}] s")
        print(f"optimal load c_e = {opt.load:.3g} N m s -> mean power {opt.power * 1e6:.3g} uW")
        loads = opt.loads
    ds = rj.harvest_dataset(
        body,
        freqs,
        amps,
        loads,
        t1=args.t1,
        t_avg=args.t_avg,
        load_fraction=args.load_fraction,
        drag=drag,
        progress=not args.quiet,
    )
    if args.load is not None:
        print(f"{'f (Hz)':>8} {'A (m/s^2)':>10} {'c_e (N m s)':>12} {'P (uW)':>10} {'n_rms (rad/s)':>14} {'eff':>6} ok")
        for f in ds.freq.values:
            for a in ds.accel_amplitude.values:
                for ce in ds["load"].values:
                    r = ds.sel(freq=f, accel_amplitude=a, load=ce)
                    print(
                        f"{f:8.3g} {a:10.3g} {ce:12.3g} {float(r.power) * 1e6:10.4g} {float(r.mean_spin):14.4g} "
                        f"{float(r.efficiency):6.3f} {not bool(r.failed)}"
                    )
    bad = int(ds.failed.sum())
    if bad:
        print(f"rattlejax: warning: {bad} of {ds.failed.size} lanes failed, marked NaN", file=sys.stderr)
    ds.attrs["body"] = c.body_label(args)
    if args.out:
        c.make_parent(args.out)
        from .. import _io

        if args.out.lower().endswith(".csv"):
            _io.write_csv(ds, args.out)
        else:
            _io.write_netcdf(ds, args.out)
        print(f"wrote {args.out}")
    if args.plot:
        c.make_parent(args.plot)
        plot_map(ds, args.plot)
        print(f"wrote {args.plot}")
    result = {
        "body": c.body_label(args),
        "window_s": [args.t1 - args.t_avg, args.t1],
        "freq_hz": c.json_list(ds.freq.values),
        "accel_amplitude": c.json_list(ds.accel_amplitude.values),
        "load": c.json_list(ds["load"].values),
        "power_w": [c.finite_or_none(x) for x in np.asarray(ds.power.values).ravel()],
        "power_dims": list(ds.power.dims),
        "failed_lanes": bad,
        "out": args.out,
        "plot": args.plot,
    }
    if opt is not None:
        result["optimal_load"] = float(opt.load)
        result["optimal_power_w"] = float(opt.power)
    emit(result)
    return 0
