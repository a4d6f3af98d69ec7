"""`rattlejax plot`: resonance curve (1-D sweep) or heat map (2-D sweep) as PNG."""

from __future__ import annotations

import os

import numpy as np


def register(sub) -> None:
    p = sub.add_parser("plot", help="plot a sweep file (.nc or .csv): resonance curve or heat map (PNG)")
    p.add_argument("path", help="sweep output of `rattlejax sweep` (.nc or .csv)")
    p.add_argument("--out", help="PNG path (default: the input with .png)")
    p.add_argument("--var", default="spin", help="variable to plot (default spin)")
    p.set_defaults(func=run)


def load(path):
    import xarray as xr

    if not os.path.exists(path):
        raise ValueError(f"no such sweep file: {path!r}")
    if path.endswith(".csv"):
        import pandas as pd

        df = pd.read_csv(path)
        index = ["freq"] if df.columns[0] == "freq" else [df.columns[0], "freq"]
        return xr.Dataset.from_dataframe(df.set_index(index))
    with xr.open_dataset(path) as ds:
        return ds.load()


def plot_dataset(ds, out, var="spin"):
    """Write a PNG: line plot over `freq` for 1-D data, heat map for (param, freq) data."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if var not in ds:
        raise ValueError(f"variable {var!r} not in the file; has {sorted(ds.data_vars)}")
    da = ds[var]
    units = da.attrs.get("units", "")
    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=120)
    if da.ndim == 1:
        ax.plot(ds.freq, da, "-", lw=1.2)
        bad = ds["failed"].values | ds["invalid"].values if "invalid" in ds else np.zeros(da.shape, bool)
        if bad.any():
            ax.plot(ds.freq.values[bad], np.nan_to_num(da.values[bad]), "rx", label="failed/invalid")
            ax.legend()
        i = int(np.nanargmax(da.values))
        ax.axvline(float(ds.freq[i]), color="0.7", lw=0.8)
        ax.set_title(f"peak {float(da[i]):.3g} {units} at {float(ds.freq[i]):.3g} Hz")
        ax.set_xlabel("base frequency (Hz)")
        ax.set_ylabel(f"{var} ({units})")
    elif da.ndim == 2:
        bdim = [d for d in da.dims if d != "freq"][0]
        # the body coordinate that varies is the y axis
        cands = [c for c in ds.coords if ds[c].dims == (bdim,) and c != bdim and np.ptp(ds[c].values) > 0]
        cands.sort(key=lambda c: "units" not in ds[c].attrs)
        ycoord = bdim if "units" in ds[bdim].attrs else (cands[0] if cands else bdim)
        y = ds[ycoord].values
        m = ax.pcolormesh(ds.freq.values, y, da.transpose(bdim, "freq").values, shading="auto", cmap="viridis")
        fig.colorbar(m, ax=ax, label=f"{var} ({units})")
        ax.set_xlabel("base frequency (Hz)")
        ax.set_ylabel(f"{ycoord} ({ds[ycoord].attrs.get('units', '')})")
        ax.set_title(f"{var} over {da.size} lanes")
    else:
        raise ValueError(f"can only plot 1-D or 2-D sweeps, {var} has dims {da.dims}")
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return out


def run(args) -> int:
    ds = load(args.path)
    out = args.out or os.path.splitext(args.path)[0] + ".png"
    plot_dataset(ds, out, args.var)
    print(f"wrote {out}")
    return 0
