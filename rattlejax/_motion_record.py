"""Reading and checking a record of measured motion (gyro, accelerometer, spin) for `identify_motion`.

A record has a coordinate `time` (s) and any subset of the variables `w1, w2, w3`
(body-frame angular velocity, rad/s), `u1, u2, u3` (the upward vertical in body axes,
dimensionless: what a resting accelerometer reads, normalised; it is rattlejax's state
`u`) and `spin` (rad/s, $n = -\\omega\\cdot\\hat u$). It comes as an `xarray.Dataset`, a
NetCDF file or a CSV file whose header names every column with its unit in brackets
(`time [s], w1 [rad/s], ..., u1 [1]`); angular rates may also be given in deg/s.
"""

from __future__ import annotations

import math
import os

import numpy as np

from ._timeseries import LONG_NAMES, UNITS

#: The variables a motion record may hold, in the order fits report them.
MOTION_VARIABLES = ("w1", "w2", "w3", "u1", "u2", "u3", "spin")

MOTION_UNITS = {"time": "s", **{k: UNITS[k] for k in MOTION_VARIABLES}}
MOTION_LONG_NAMES = {"time": "time", **{k: LONG_NAMES[k] for k in MOTION_VARIABLES}}

# unit spellings accepted per kind, with the factor to SI
_RATE_UNITS = {
    "rad/s": 1.0,
    "rad s-1": 1.0,
    "rad s^-1": 1.0,
    "rad.s-1": 1.0,
    "rad/sec": 1.0,
    "1/s": 1.0,
    "s-1": 1.0,
    "deg/s": math.pi / 180.0,
    "deg s-1": math.pi / 180.0,
    "degree/s": math.pi / 180.0,
    "degrees/s": math.pi / 180.0,
    "dps": math.pi / 180.0,
}
_TIME_UNITS = {"s": 1.0, "sec": 1.0, "second": 1.0, "seconds": 1.0, "ms": 1e-3}
_UNIT_FREE = {"1": 1.0, "": 1.0, "-": 1.0, "dimensionless": 1.0}
_KINDS = {
    "time": (_TIME_UNITS, "s (or ms)"),
    "w1": (_RATE_UNITS, "rad/s (or deg/s)"),
    "w2": (_RATE_UNITS, "rad/s (or deg/s)"),
    "w3": (_RATE_UNITS, "rad/s (or deg/s)"),
    "spin": (_RATE_UNITS, "rad/s (or deg/s)"),
    "u1": (_UNIT_FREE, "1 (dimensionless)"),
    "u2": (_UNIT_FREE, "1 (dimensionless)"),
    "u3": (_UNIT_FREE, "1 (dimensionless)"),
}
_TIME_NAMES = ("time", "t")

#: The fewest samples a record must hold.
MIN_SAMPLES = 8


def _factor(var: str, unit, where: str) -> float:
    table, want = _KINDS[var]
    if unit is None:
        raise ValueError(
            f"{where}: {var!r} has no unit; give it one ({want}), e.g. a CSV header '{var} [{want.split()[0]}]' "
            f"or the NetCDF attribute units = '{want.split()[0]}'"
        )
    key = " ".join(str(unit).strip().lower().split())
    if key not in table:
        raise ValueError(f"{where}: {var!r} is in {unit!r}, which is not a unit of {var}; use {want}")
    return table[key]


def _split_header(cell: str) -> tuple[str, str | None]:
    """'w1 [rad/s]' -> ('w1', 'rad/s'); 'w1 (rad/s)' too; 'w1' -> ('w1', None)."""
    cell = cell.strip()
    for op, cl in (("[", "]"), ("(", ")")):
        if op in cell and cell.rstrip().endswith(cl):
            i = cell.index(op)
            return "".join(cell[:i].lower().split()), cell[i + 1 : -1].strip()
    return "".join(cell.lower().split()), None


def _check_columns(t, cols: dict, where: str, row_of=None) -> None:
    """The checks every record passes, whatever file it came from."""
    row = (lambda i: f"row {i + 1}") if row_of is None else row_of
    if t.size < MIN_SAMPLES:
        raise ValueError(f"{where}: a motion record needs at least {MIN_SAMPLES} samples, got {t.size}")
    bad = ~np.isfinite(t)
    for name, v in cols.items():
        bad_v = ~np.isfinite(v)
        if bad_v.any():
            i = int(np.argmax(bad_v))
            raise ValueError(
                f"{where}: {name} is {float(v[i])!r} at {row(i)} (t = {float(t[i])!r} s); a record must be finite: drop the "
                "rows with missing values (or interpolate them) before fitting"
            )
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(f"{where}: time is {float(t[i])!r} at {row(i)}; times must be finite")
    d = np.diff(t)
    if np.any(d == 0):
        i = int(np.argmax(d == 0))
        raise ValueError(
            f"{where}: time {float(t[i])!r} s is repeated ({row(i)} and {row(i + 1)}); give each sample once"
        )
    if np.any(d < 0):
        i = int(np.argmax(d < 0))
        raise ValueError(
            f"{where}: times are not sorted: {row(i)} has t = {float(t[i])!r} s and {row(i + 1)} t = {float(t[i + 1])!r} s; "
            "sort the record by time"
        )
    us = [k for k in ("u1", "u2", "u3") if k in cols]
    if len(us) == 3:
        norm = np.sqrt(cols["u1"] ** 2 + cols["u2"] ** 2 + cols["u3"] ** 2)
        if np.any(np.abs(norm - 1.0) > 0.5):
            i = int(np.argmax(np.abs(norm - 1.0)))
            raise ValueError(
                f"{where}: |u| = {norm[i]:.3g} at {row(i)} (t = {float(t[i])!r} s); u1..u3 are the components of a unit "
                "vector (divide an accelerometer's reading by its magnitude or by g)"
            )


def _dataset(t, cols: dict, attrs: dict):
    import xarray as xr

    ds = xr.Dataset(
        {k: ("time", cols[k], {"units": MOTION_UNITS[k], "long_name": MOTION_LONG_NAMES[k]}) for k in cols},
        coords={"time": ("time", t, {"units": "s", "long_name": "time", "standard_name": "time"})},
        attrs=attrs,
    )
    return ds


def _from_dataset(ds, where: str):
    names = {str(k).lower(): k for k in list(ds.data_vars) + list(ds.coords)}
    tname = next((names[n] for n in _TIME_NAMES if n in names), None)
    if tname is None:
        raise ValueError(f"{where}: no coordinate 'time' (s); the record has {sorted(map(str, names.values()))}")
    t = np.asarray(ds[tname].values, np.float64).ravel() * _factor("time", ds[tname].attrs.get("units"), where)
    cols = {}
    for var in MOTION_VARIABLES:
        if var in names:
            da = ds[names[var]]
            if da.ndim != 1 or da.size != t.size:
                raise ValueError(f"{where}: {var} must be one value per time ({t.size}), got shape {tuple(da.shape)}")
            cols[var] = np.asarray(da.values, np.float64) * _factor(var, da.attrs.get("units"), where)
    if not cols:
        raise ValueError(
            f"{where}: no motion variable; a record holds some of {', '.join(MOTION_VARIABLES)} beside time, "
            f"this one has {sorted(map(str, ds.data_vars))}"
        )
    return t, cols


def _from_csv(path: str):
    from ._waveforms import read_csv_rows

    rows = read_csv_rows(path, example="time [s],w1 [rad/s],w2 [rad/s],w3 [rad/s]")
    header_line, header = rows[0]
    parsed = [_split_header(h) for h in header]
    names = [n for n, _ in parsed]
    where = f"CSV file {path!r}"
    tcol = next((names.index(n) for n in _TIME_NAMES if n in names), None)
    if tcol is None:
        raise ValueError(f"{where} has no time column; header is {header!r} (expected e.g. 'time [s],w1 [rad/s],...')")
    use = [(i, n) for i, n in enumerate(names) if n in MOTION_VARIABLES]
    if not use:
        raise ValueError(f"{where} has no motion column ({', '.join(MOTION_VARIABLES)}); header is {header!r}")
    dup = sorted({n for _, n in use if sum(1 for _, m in use if m == n) > 1})
    if dup:
        raise ValueError(f"{where}: the columns {dup} appear more than once in the header {header!r}")
    factors = {"time": _factor("time", parsed[tcol][1], where)}
    for i, n in use:
        factors[n] = _factor(n, parsed[i][1], where)
    data = np.full((len(rows) - 1, 1 + len(use)), np.nan)
    for r, (line, cells) in enumerate(rows[1:]):
        for j, i in enumerate([tcol] + [i for i, _ in use]):
            try:
                cell = cells[i].strip()
            except IndexError:
                raise ValueError(f"{where}, line {line}: has {len(cells)} cells, the header {len(header)}") from None
            if cell.lower() in ("", "nan", "na", "null"):
                continue  # a missing value: reported below with its time
            try:
                data[r, j] = float(cell)
            except ValueError:
                raise ValueError(f"{where}, line {line}: cannot read a number from {cell!r}") from None
    lines = [line for line, _ in rows[1:]]
    t = data[:, 0] * factors["time"]
    cols = {n: data[:, 1 + j] * factors[n] for j, (_, n) in enumerate(use)}
    return t, cols, (lambda i: f"line {lines[i]}")


def read_motion_record(record):
    r"""Read and check a record of measured motion.

    **Arguments:**

    - `record`: an `xarray.Dataset` with coordinate `time` and some of the variables
        `w1, w2, w3` (rad/s), `u1, u2, u3` (dimensionless), `spin` (rad/s), each with a
        `units` attribute; or the path of a NetCDF file holding one; or the path of a CSV
        file with a header row such as `time [s],w1 [rad/s],w2 [rad/s],w3 [rad/s],u1 [1],...`
        (lines starting with `#` are skipped). Angular rates in deg/s and times in ms are
        converted. Other variables and columns are ignored.

    **Returns:**

    An `xarray.Dataset` in SI units (time in s, rates in rad/s) with the motion
    variables found, float64, with units and long names.

    **Raises:**

    `ValueError` naming the file (and line) at fault: a missing file, no time or no
    motion variable, a unit missing or of the wrong kind, a value that is not a number
    or not finite (a NaN row), times repeated or not sorted, fewer than 8 samples, or
    u1..u3 that are far from a unit vector. `TypeError` for a record of another type.
    """
    import xarray as xr

    if isinstance(record, xr.Dataset):
        where = "motion record"
        t, cols = _from_dataset(record, where)
        row_of = None
    elif isinstance(record, (str, os.PathLike)):
        path = os.fspath(record)
        where = f"motion record {path!r}"
        if os.path.isdir(path):
            raise ValueError(f"{where} is a folder, not a file")
        if not os.path.isfile(path):
            raise ValueError(f"{where} does not exist")
        ext = os.path.splitext(path)[1].lower()
        if ext == ".csv":
            t, cols, row_of = _from_csv(path)
        elif ext in (".nc", ".nc4", ".netcdf"):
            try:
                with xr.open_dataset(path) as ds:
                    ds = ds.load()
            except Exception as e:  # a broken file: say so in one line
                raise ValueError(f"{where} cannot be read as NetCDF: {e}") from None
            t, cols = _from_dataset(ds, where)
            row_of = None
        else:
            raise ValueError(f"{where}: give a .csv or .nc file, got the extension {ext!r}")
    else:
        raise TypeError(
            f"record must be an xarray.Dataset or the path of a CSV or NetCDF file, got {type(record).__name__}"
        )
    _check_columns(t, cols, where, row_of)
    return _dataset(t, cols, {"source": where})


def write_motion_record(ds, path) -> None:
    """Write a motion record (e.g. a synthetic one) as CSV with a units header, or NetCDF."""
    path = os.fspath(path)
    if path.lower().endswith(".csv"):
        names = [k for k in MOTION_VARIABLES if k in ds]
        header = ",".join(["time [s]"] + [f"{k} [{MOTION_UNITS[k]}]" for k in names])
        data = np.column_stack([np.asarray(ds["time"].values)] + [np.asarray(ds[k].values) for k in names])
        np.savetxt(path, data, delimiter=",", header=header, comments="", fmt="%.10g")
        return
    from . import _io

    out = _io.describe_file(ds.copy(), title="rattlejax motion record", source="rattlejax.write_motion_record")
    _io.write_netcdf(out, path)
