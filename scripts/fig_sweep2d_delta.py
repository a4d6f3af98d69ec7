"""2-D sweep: spin at t = 10 s over base frequency x delta for paper-I geometry (thousands of
lanes), heat map, resumable NetCDF. Rerunning after an interruption resumes.

Usage: python scripts/fig_sweep2d_delta.py [--out out/figures] [--n-freq 96] [--n-delta 32] [--quick]
"""

import argparse
import os

import numpy as np

import rattlejax as rj


def delta_batch(body, deltas):
    """A batch of solid ellipsoids equal to `body` except for delta (rad)."""
    n = len(deltas)
    return rj.Rattleback.solid_ellipsoid(
        np.full(n, float(body.mass)),
        np.tile(np.asarray(body.semi_axes), (n, 1)),
        np.asarray(deltas),
        np.full(n, float(body.com_offset)),
    )


def spin_size(ds):
    return ds.spin.size


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/figures")
    ap.add_argument("--n-freq", "--nfreq", dest="nfreq", type=int, default=96)
    ap.add_argument("--n-delta", "--ndelta", dest="ndelta", type=int, default=32)
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    nf, nd = (24, 8) if a.quick else (a.nfreq, a.ndelta)
    deltas = np.linspace(0.02, 0.6, nd)
    bodies = delta_batch(rj.PRESETS["paper-I"], deltas)
    freqs = np.linspace(2.0, 38.0, nf)
    ds = rj.sweep(
        bodies,
        freqs,
        method="fixed-dopri8",
        steps_per_period=8,
        chunk_size=512,
        body_dim="delta_index",
        output=os.path.join(a.out, "sweep2d_delta.nc"),
    )
    png = os.path.join(a.out, "sweep2d_delta.png")
    # heat map with the linear prediction 2 f_coupled(delta) and the invalid (lift-off) lanes
    import jax
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fpred = np.asarray(jax.vmap(rj.predicted_resonance_hz)(bodies))
    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=120)
    m = ax.pcolormesh(freqs, deltas, ds.spin.values, shading="auto", cmap="viridis")
    fig.colorbar(m, ax=ax, label="spin at t = 10 s (rad/s)")
    ax.plot(fpred, deltas, "w--", lw=1, label="predicted_resonance_hz (2 f_coupled)")
    bad = ds.invalid.values | ds.failed.values
    if bad.any():
        jj, ii = np.nonzero(bad)
        ax.plot(freqs[ii], deltas[jj], "rx", ms=4, label="invalid (lift-off) / failed")
    ax.set_xlabel("base frequency (Hz)")
    ax.set_ylabel("delta (rad)")
    ax.set_title(f"paper-I geometry, 3 m/s^2: {spin_size(ds)} lanes")
    ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    fig.savefig(png)
    spin = ds.spin.values
    i, j = np.unravel_index(np.nanargmax(spin), spin.shape)
    print(
        f"{spin.size} lanes, max spin {spin[i, j]:.2f} rad/s at delta {deltas[i]:.3f} rad, {freqs[j]:.2f} Hz; "
        f"{int(ds.failed.sum())} failed, {int(ds.invalid.sum())} invalid"
    )


if __name__ == "__main__":
    main()
