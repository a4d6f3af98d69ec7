"""Time-series output of a single run: tables, files and the paper's Fig. reversal plot.

Effects live here (files, matplotlib), never in the physics modules.
"""

from __future__ import annotations

import pathlib

import jax
import numpy as np

from ._dynamics import Model, contact_force, energy
from ._simulate import Solution


def solution_table(sol: Solution, model: Model) -> dict[str, np.ndarray]:
    """Columns of a run at its save times: t, w1..3, u1..3, spin, energy, normal force, friction demand.

    **Returns:**

    A dict of 1-D numpy arrays (SI units: s, rad/s, J, N, dimensionless).
    """
    ys = sol.ys
    cf = jax.vmap(contact_force, (0, 0, None))(sol.ts, ys, model)
    E = jax.vmap(energy, (0, None))(ys, model)
    ys = np.asarray(ys)
    cols = {"t": np.asarray(sol.ts)}
    for i, name in enumerate(("w1", "w2", "w3", "u1", "u2", "u3")):
        cols[name] = ys[:, i]
    cols["spin"] = np.asarray(sol.spin)
    cols["energy"] = np.asarray(E)
    cols["normal_force"] = np.asarray(cf.normal)
    cols["friction_demand"] = np.asarray(cf.friction_demand)
    return cols


UNITS = {
    "t": "s",
    "w1": "rad/s",
    "w2": "rad/s",
    "w3": "rad/s",
    "u1": "1",
    "u2": "1",
    "u3": "1",
    "spin": "rad/s",
    "energy": "J",
    "normal_force": "N",
    "friction_demand": "1",
}


LONG_NAMES = {
    "t": "time",
    "w1": "body-frame angular velocity, component 1 (roll rate)",
    "w2": "body-frame angular velocity, component 2 (pitch rate)",
    "w3": "body-frame angular velocity, component 3",
    "u1": "upward vertical in body axes, component 1",
    "u2": "upward vertical in body axes, component 2",
    "u3": "upward vertical in body axes, component 3",
    "spin": "spin rate n = -w.u",
    "energy": "mechanical energy (kinetic + potential, platform frame)",
    "normal_force": "normal contact force (<= 0: the body would lift off)",
    "friction_demand": "tangential / normal contact force: the friction coefficient rolling needs",
}


def write_table(cols: dict[str, np.ndarray], path: str | pathlib.Path, attrs: dict | None = None) -> list[pathlib.Path]:
    """Write the columns as CSV (`path` with .csv; a header of names with units) and
    NetCDF (.nc; units, long names and the attributes of `rattlejax._io.describe_file`);
    return the paths written."""
    import xarray as xr

    from . import _io

    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    csv = path.with_suffix(".csv")
    names = list(cols)
    header = ",".join(f"{n} [{UNITS.get(n, '')}]" for n in names)
    np.savetxt(csv, np.column_stack([cols[n] for n in names]), delimiter=",", header=header, comments="")
    ds = xr.Dataset(
        {
            n: ("t", cols[n], {"units": UNITS.get(n, ""), **({"long_name": LONG_NAMES[n]} if n in LONG_NAMES else {})})
            for n in names
            if n != "t"
        },
        coords={"t": ("t", cols["t"], {"units": "s", "long_name": "time", "standard_name": "time"})},
        attrs={k: (v if isinstance(v, (int, float)) else str(v)) for k, v in (attrs or {}).items()},
    )
    _io.describe_file(
        ds,
        title="rattlejax time series: one run of a rattleback (Nanda, Singla & Karami 2016)",
        source=str((attrs or {}).get("command", "rattlejax.write_solution_table")),
    )
    nc = path.with_suffix(".nc")
    _io.write_netcdf(ds, nc)
    return [csv, nc]


def plot_run(cols: dict[str, np.ndarray], path: str | pathlib.Path, title: str = "") -> pathlib.Path:
    """Spin rate (top) and roll/pitch rates (bottom) against time, as in the paper's Fig. reversal."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig = Figure(figsize=(8, 5.5))  # its own Agg canvas: the user's pyplot backend is untouched
    FigureCanvasAgg(fig)
    a, b = fig.subplots(2, 1, sharex=True)
    a.plot(cols["t"], cols["spin"], color="C3")
    a.set_ylabel(r"spin rate $n = -\omega\cdot\hat u$ (rad/s)")
    a.axhline(0, color="k", lw=0.5)
    b.plot(cols["t"], cols["w1"], lw=0.7, label=r"roll $\omega_1$")
    b.plot(cols["t"], cols["w2"], lw=0.7, label=r"pitch $\omega_2$")
    b.set_xlabel("t (s)")
    b.set_ylabel("rad/s")
    b.legend(loc="upper right")
    if title:
        a.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path
