"""`rattlejax plot`: resonance curve (1-D sweep) or heat map (2-D sweep) as PNG."""

from __future__ import annotations

import os

import rattlejax as rj

from . import _common as c


def register(sub) -> None:
    p = sub.add_parser(
        "plot",
        help="plot a sweep file (.nc or .csv): resonance curve or heat map (PNG)",
        description="Plot the output of `rattlejax sweep`: a resonance curve with the predicted "
        "resonance for one body, a heat map for a body-parameter sweep. Failed and invalid lanes "
        "are marked.",
    )
    p.add_argument("path", help="sweep output of `rattlejax sweep` (.nc or .csv)")
    c.add_out_option(p, "PNG file", "the input with .png")
    c.add_json_option(p)
    p.add_argument("--var", default="spin", help="variable to plot (default %(default)s)")
    p.set_defaults(func=run, datasets=True)


def load(path: str):
    """The sweep dataset in `path` (.nc or .csv), or a ValueError saying what is wrong with the file."""
    import xarray as xr

    if not os.path.exists(path):
        raise ValueError(f"no such sweep file: {path!r}")
    if os.path.isdir(path):
        raise ValueError(f"{path!r} is a folder; give a sweep file (.nc or .csv)")
    if path.lower().endswith(".csv"):
        import pandas as pd

        try:
            df = pd.read_csv(path)
        except (UnicodeDecodeError, ValueError) as e:  # pandas' parser errors are ValueErrors
            raise ValueError(f"{path!r} is not a CSV table ({c.one_line(e)})") from None
        from .._io import split_csv_column

        heads = [split_csv_column(str(k)) for k in df.columns]  # "freq [Hz]": name and unit
        df.columns = [name for name, _ in heads]
        units = {name: unit for name, unit in heads if unit}
        if "freq" not in df.columns:
            raise ValueError(
                f"{path!r} is not a sweep file: it has no 'freq' column "
                f"(columns: {', '.join(map(str, df.columns[:8]))})"
            )
        index = ["freq"] if df.columns[0] == "freq" else [df.columns[0], "freq"]
        ds = xr.Dataset.from_dataframe(df.set_index(index))
        for name, unit in units.items():
            ds[name].attrs["units"] = unit
        return ds
    try:
        with xr.open_dataset(path) as ds:
            ds = ds.load()
    except (OSError, ValueError) as e:
        if "xarray's currently installed IO backends" in str(e):
            raise ValueError(
                f"cannot read {path!r}: it is neither NetCDF nor CSV; give a sweep file written by `rattlejax sweep`"
            ) from None
        raise ValueError(
            f"cannot read {path!r} as NetCDF ({c.one_line(e)}); if it is a damaged sweep output, delete it "
            "and rerun the sweep"
        ) from None
    if "freq" not in ds.dims:
        what = " (it looks like a `rattlejax simulate` time series)" if "t" in ds.dims else ""
        raise ValueError(
            f"{path!r} is not a sweep file: it has no 'freq' dimension{what}; "
            "`rattlejax plot` plots outputs of `rattlejax sweep`"
        )
    return ds


def status_counts(ds) -> str:
    """'3 successful; 2 failed (why)' from the `status` variable (or the `failed` flags)."""
    import numpy as np

    if "status" in ds:
        vals, counts = np.unique(np.asarray(ds["status"].values).ravel(), return_counts=True)
        names = rj.STATUS_MEANINGS
        parts = []
        for v, n in zip(vals.tolist(), counts.tolist()):
            why = names.get(int(v), f"status {int(v)}")
            parts.append(f"{n} successful" if int(v) == 0 else f"{n} failed ({why})")
        return "; ".join(parts)
    if "failed" in ds:
        nf = int(np.asarray(ds["failed"].values).sum())
        return f"{ds['failed'].size - nf} successful; {nf} failed"
    return f"{ds['spin'].size if 'spin' in ds else 0} lanes"


def accuracy_summary(ds) -> str:
    """'accuracy: 30 met tol = 1e-06, 4 refined, 2 sensitive, 0 not met; largest estimated error 3e-07 rad/s'."""
    import numpy as np

    if "accuracy" not in ds:
        return "accuracy: no error estimate in this file"
    code = np.asarray(ds["accuracy"].values).ravel()
    err = np.asarray(ds["spin_error"].values, np.float64).ravel()
    refined = int((np.asarray(ds["refinements"].values) > 0).sum()) if "refinements" in ds else 0
    largest = f"{np.nanmax(err):.2g}" if np.isfinite(err).any() else "none"
    tol = ds.attrs.get("tol", "none")
    if "tol_met" not in ds:
        return f"accuracy: no tol given; largest estimated spin error {largest} rad/s"
    # the codes by name, from the file's own CF flags
    flags = ds["accuracy"].attrs
    by_name = dict(zip(str(flags["flag_meanings"]).split(), np.asarray(flags["flag_values"]).tolist()))

    def count(name):
        return int((code == by_name[name]).sum())

    sensitive = (
        "sensitive (window mean over 8 perturbed initial states, spin_error its standard error)"
        if "spin_spread" in ds
        else "sensitive (spin at t1 not computable to tol)"
    )
    return (
        f"accuracy: {count('met')} of {code.size} lanes met tol = {tol} rad/s, {refined} refined, "
        f"{count('sensitive')} {sensitive}, "
        f"{count('not_met')} not met; largest estimated spin error {largest} rad/s"
    )


def describe_body(ds) -> str:
    """The body of a sweep: the label the CLI recorded, a preset name when its parameters are a preset's,
    else its numbers."""
    import numpy as np

    if ds.attrs.get("body_label"):
        return str(ds.attrs["body_label"])
    keys = ("mass", "a1", "a2", "a3", "delta", "com_offset")
    if not all(k in ds.coords and ds[k].ndim == 0 for k in keys):
        return ""
    v = {k: float(ds[k]) for k in keys}
    for name, b in rj.PRESETS.items():
        ref = [float(b.mass), *map(float, b.semi_axes), float(b.delta), float(b.com_offset)]
        if np.allclose([v[k] for k in keys], ref, rtol=1e-9, atol=1e-15):
            return name
    return (
        f"M {v['mass'] * 1e3:.3g} g, a ({v['a1'] * 1e3:.3g}, {v['a2'] * 1e3:.3g}, {v['a3'] * 1e3:.3g}) mm, "
        f"delta {v['delta']:.3g} rad"
    )


def _predicted_hz(ds):
    keys = ("mass", "a1", "a2", "a3", "I11", "I22", "I33", "delta", "com_offset")
    if not all(k in ds.coords and ds[k].ndim == 0 for k in keys):
        return None
    v = {k: float(ds[k]) for k in keys}
    body = rj.Rattleback(
        v["mass"], [v["a1"], v["a2"], v["a3"]], [v["I11"], v["I22"], v["I33"]], v["delta"], v["com_offset"]
    )
    f = float(rj.predicted_resonance_hz(body, float(ds.attrs.get("g", rj.G))))
    return f if f == f else None


def plot_dataset(ds, out, var="spin"):
    """Write a PNG: line plot over `freq` for 1-D data, heat map for (body, freq) data."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    if var not in ds:
        raise ValueError(f"--var {var!r} is not in the file; it has {', '.join(sorted(map(str, ds.data_vars)))}")
    da = ds[var]
    units = da.attrs.get("units", "")
    if da.ndim == 2:
        bdim = [d for d in da.dims if d != "freq"][0]
        da = da.transpose(bdim, "freq")
    values = np.asarray(da.values, dtype=float)
    ok = np.isfinite(values)
    bad = ~ok
    for flag in ("failed", "invalid"):
        if flag in ds:
            bad |= np.asarray(ds[flag].broadcast_like(da).transpose(*da.dims).values, bool)
    amp = np.asarray(ds["accel_amplitude"].values) if "accel_amplitude" in ds else None
    forcing = f"{float(amp.ravel()[0]):.3g} m/s^2" if amp is not None and np.ptp(amp) == 0 else "platform"
    t1 = ds.attrs.get("t1")
    horizon = f", t1 = {float(t1):g} s" if t1 is not None else ""
    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=120)
    if da.ndim == 1:
        freq = ds.freq.values
        ax.plot(freq, values, ".-", lw=1.2, ms=3)
        if bad.any():
            ax.plot(
                freq[bad],
                np.where(np.isfinite(values[bad]), values[bad], 0.0),
                "rx",
                label="failed/invalid (failed lanes at 0)",
            )
        f_pred = _predicted_hz(ds)
        if f_pred is not None:
            ax.axvline(f_pred, color="C3", ls="--", lw=0.8, label=f"predicted 2 f_coupled = {f_pred:.3g} Hz")
        body = describe_body(ds) or "sweep"
        if ok.any():
            i = int(np.nanargmax(np.where(ok, values, -np.inf)))
            ax.axvline(float(freq[i]), color="0.7", lw=0.8)
            peak = f"peak {values[i]:.3g} {units} at {float(freq[i]):.3g} Hz"
        else:
            peak = f"all {values.size} lanes failed"
        ax.set_title(f"{body}, {forcing}{horizon}: {peak}", fontsize=9)
        ax.set_xlabel("platform frequency (Hz)")
        ax.set_ylabel(f"{var} ({units})")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    elif da.ndim == 2:
        # the body coordinate that varies is the y axis
        cands = [
            k
            for k in ds.coords
            if ds[k].dims == (bdim,)
            and k != bdim
            and np.issubdtype(ds[k].dtype, np.number)
            and np.ptp(ds[k].values) > 0
        ]
        cands.sort(key=lambda k: "units" not in ds[k].attrs)
        ycoord = bdim if "units" in ds[bdim].attrs else (cands[0] if cands else bdim)
        y = ds[ycoord].values
        m = ax.pcolormesh(ds.freq.values, y, values, shading="auto", cmap="viridis")
        fig.colorbar(m, ax=ax, label=f"{var} ({units})")
        if bad.any():
            jj, ii = np.nonzero(bad)
            ax.plot(ds.freq.values[ii], y[jj], "rx", ms=3, label="failed/invalid")
            ax.legend(fontsize=7, loc="upper right")
        ax.set_xlabel("platform frequency (Hz)")
        ax.set_ylabel(f"{ycoord} ({ds[ycoord].attrs.get('units', '')})")
        body = describe_body(ds)
        ax.set_title(
            f"{body + ': ' if body else ''}{var} over {da.size} lanes, {forcing}{horizon}"
            + ("" if ok.any() else ": all lanes failed"),
            fontsize=9,
        )
    else:
        raise ValueError(f"can only plot 1-D or 2-D sweeps, {var} has dims {da.dims}")
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return out


def run(args) -> int:
    with c.json_output(args) as emit:
        return _run(args, emit)


def _run(args, emit) -> int:
    out = args.out or os.path.splitext(args.path)[0] + ".png"
    c.require(out.lower().endswith(".png"), f"--out must end in .png, got {out!r}")
    c.check_writable(out)
    ds = load(args.path)
    c.make_parent(out)
    plot_dataset(ds, out, args.var)
    print(f"{args.path}: {status_counts(ds)}")
    print(f"wrote {out}")
    emit({"input": args.path, "var": args.var, "out": out, "lanes": status_counts(ds)})
    return 0
