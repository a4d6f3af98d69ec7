"""`rattlejax harvest`: microwatts a rattleback harvester delivers on a vibrating machine, and with which load."""

from __future__ import annotations

import numpy as np

from ._cli_common import add_body_options, body_from_args, parse_floats


def _floats(text, name):
    return np.asarray(parse_floats(text, name))


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "harvest",
        help="mean electrical power of a rattleback harvester, optimal load, power maps",
        description=(
            "Mean power c_e <n^2> (W) delivered to an electromagnetic load on the spin, from the paper's "
            "initial condition, base a(t) = A cos(2 pi f t). Without --load, searches the optimal load."
        ),
    )
    add_body_options(p)
    p.add_argument("--freq", default="19", help="base frequency in Hz (comma list for a map), default 19")
    p.add_argument("--accel", default="3", help="base acceleration amplitude in m/s^2 (comma list for a map), default 3")
    p.add_argument("--load", help="load coefficient c_e in N m s (comma list for a map); default: search the optimum")
    p.add_argument("--bounds", default="1e-9,1e-4", help="load search bracket lo,hi in N m s (default 1e-9,1e-4)")
    p.add_argument("--n-grid", type=int, default=13, help="load search: loads per round (default 13)")
    p.add_argument("--n-refine", type=int, default=2, help="load search: refinement rounds (default 2)")
    p.add_argument("--load-fraction", type=float, default=1.0, help="R_L/(R_L+R_coil), share of c_e n^2 reaching the load")
    p.add_argument("--t1", type=float, default=60.0, help="run length in s (default 60)")
    p.add_argument("--t-avg", type=float, default=40.0, help="averaging window [t1 - t_avg, t1] in s (default 40)")
    p.add_argument("--drag", choices=("none", "cgs", "si"), default="none", help="other dissipation: the paper's drag read in cgs/si, or none")
    p.add_argument("--out", help="write the result grid as a netCDF dataset")
    p.add_argument("--plot", help="write a heat map (two swept axes) or power-vs-load plot (PNG)")
    p.set_defaults(func=run)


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
        d = da.dims[0]
        ax.plot(ds[d], da, "o-")
        if d == "load":
            ax.set_xscale("log")
        ax.set_xlabel(f"{d} ({ds[d].attrs.get('units', '')})")
        ax.set_ylabel("mean power (uW)")
    ax.set_title(f"harvested power, window [{ds.attrs['t1_s'] - ds.attrs['t_avg_s']:g}, {ds.attrs['t1_s']:g}] s")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def run(args) -> int:
    from ._dissipation import paper_drag
    from ._harvest import harvest_dataset, optimal_load

    body = body_from_args(args)
    freqs = _floats(args.freq, "--freq")
    amps = _floats(args.accel, "--accel")
    drag = None if args.drag == "none" else paper_drag(args.drag)
    print(f"body: mass {float(body.mass) * 1e3:.4g} g, semi-axes {np.round(np.asarray(body.semi_axes) * 1e3, 3).tolist()} mm")
    if args.load is None:
        if freqs.size != 1 or amps.size != 1:
            raise ValueError("the optimal-load search takes one --freq and one --accel; give --load for a map")
        b = _floats(args.bounds, "--bounds")
        if b.size != 2:
            raise ValueError(f"--bounds must be lo,hi in N m s, got {args.bounds!r}")
        lo, hi = b
        opt = optimal_load(body, float(freqs[0]), accel_amplitude=float(amps[0]), t1=args.t1, t_avg=args.t_avg,
                           bounds=(lo, hi), load_fraction=args.load_fraction, drag=drag,
                           n_grid=args.n_grid, n_refine=args.n_refine)
        print(f"base {freqs[0]:g} Hz, {amps[0]:g} m/s^2, window [{args.t1 - args.t_avg:g}, {args.t1:g}] s")
        print(f"optimal load c_e = {opt.load:.3g} N m s -> mean power {opt.power * 1e6:.3g} uW")
        loads = opt.loads
    else:
        loads = _floats(args.load, "--load")
    ds = harvest_dataset(body, freqs, amps, loads, t1=args.t1, t_avg=args.t_avg, load_fraction=args.load_fraction,
                         drag=drag, progress=False)
    if args.load is not None:
        print(f"{'f (Hz)':>8} {'A (m/s^2)':>10} {'c_e (N m s)':>12} {'P (uW)':>10} {'n_rms (rad/s)':>14} {'eff':>6} ok")
        for f in ds.freq_hz.values:
            for a in ds.accel_amplitude.values:
                for c in ds["load"].values:
                    r = ds.sel(freq_hz=f, accel_amplitude=a, load=c)
                    print(f"{f:8.3g} {a:10.3g} {c:12.3g} {float(r.power) * 1e6:10.4g} {float(r.mean_spin):14.4g} "
                          f"{float(r.efficiency):6.3f} {bool(r.ok)}")
    bad = int((~ds.ok).sum())
    if bad:
        print(f"warning: {bad} failed lane(s), marked NaN")
    if args.out:
        ds.to_netcdf(args.out)
        print(f"wrote {args.out}")
    if args.plot:
        plot_map(ds, args.plot)
        print(f"wrote {args.plot}")
    return 0
