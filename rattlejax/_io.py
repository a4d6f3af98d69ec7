"""Batch results as files: the sweep's Dataset layout, the conventions every batch result
shares, NetCDF and CSV writers, file attributes and provenance (the resumable chunk store is
`rattlejax._batch.store`)."""

from __future__ import annotations

import hashlib
import json
import sys

import jax
import numpy as np
import xarray as xr

from ._integrate import NOT_COMPUTED, STATUS_CODES
from ._version import __version__

_UNITS = {
    "spin": "rad/s",
    "spin_t1": "rad/s",
    "peak_w1": "rad/s",
    "peak_w2": "rad/s",
    "min_normal_force": "N",
    "max_friction_demand": "1",
    "num_steps": "1",
    "num_rejected_steps": "1",
    "accel_amplitude": "m/s^2",
    "displacement_amplitude": "m",
    "freq": "Hz",
    "mass": "kg",
    "a1": "m",
    "a2": "m",
    "a3": "m",
    "I11": "kg m^2",
    "I22": "kg m^2",
    "I33": "kg m^2",
    "delta": "rad",
    "com_offset": "m",
}

_LONG = {
    "freq": "base (platform) frequency",
    "mass": "body mass",
    "a1": "semi-axis a1 (long axis)",
    "a2": "semi-axis a2",
    "a3": "semi-axis a3 (vertical at rest)",
    "I11": "principal moment of inertia I11",
    "I22": "principal moment of inertia I22",
    "I33": "principal moment of inertia I33",
    "delta": "angle between the inertia axes and the geometric axes",
    "com_offset": "centre-of-mass offset h below the geometric centre",
    "body": "body index",
    "displacement_amplitude": "platform displacement amplitude",
    "spin": "spin rate n = -w.u (at t1, or averaged over the window)",
    "spin_t1": "spin rate at t1",
    "status": "lane status (flag_values / flag_meanings; rattlejax.LaneStatus)",
    "failed": "lane failed (status != 0); its spin is NaN",
    "num_steps": "solver steps taken",
    "num_rejected_steps": "rejected adaptive steps",
    "peak_w1": "max |w1| (roll rate, body axis b1) over the run (fixed-step: every step; adaptive: sampled)",
    "peak_w2": "max |w2| (pitch rate, body axis b2) over the run (fixed-step: every step; adaptive: sampled)",
    "min_normal_force": "min normal contact force over the run (<= 0: lift-off); fixed-step methods take it at every step, adaptive ones at stats_rate_hz samples per second, so a brief lift-off between samples can be missed",
    "max_friction_demand": "max tangential/normal contact force over the run (friction coefficient needed; sampled like min_normal_force)",
    "lift_off": "min_normal_force <= 0: the rolling contact model is invalid",
    "invalid": "lift_off, or friction demand above friction_limit",
    "accel_amplitude": "platform acceleration amplitude",
}


def software_attrs() -> dict:
    """Versions of the software that produced a file (attributes)."""
    from importlib.metadata import version

    return {
        "rattlejax_version": __version__,
        "jax_version": jax.__version__,
        "diffrax_version": version("diffrax"),
    }


#: The paper every file cites (CF `references`).
PAPER_REFERENCE = (
    "Nanda, Singla & Karami, Energy harvesting using a Rattleback: Theoretical analysis and simulations "
    "of spin resonance, J. Sound Vib. 369 (2016) 195-208"
)


def describe_file(ds: xr.Dataset, *, title: str, source: str) -> xr.Dataset:
    """The attributes every NetCDF file rattlejax writes carries (CF-1.8): `Conventions`,
    `title`, `references` (the paper), `history` (UTC time, what wrote it, the versions), the
    software versions, and `flag_values`/`flag_meanings` on boolean variables. In place."""
    import datetime

    ds.attrs.update(software_attrs())
    ds.attrs["Conventions"] = "CF-1.8"
    ds.attrs["title"] = title
    ds.attrs.setdefault("references", PAPER_REFERENCE)
    now = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
    ds.attrs["history"] = f"{now} {source} (rattlejax {__version__}, jax {jax.__version__})"
    for v in ds.variables.values():
        if v.dtype == bool:
            v.attrs.setdefault("flag_values", np.array([0, 1], np.int8))
            v.attrs.setdefault("flag_meanings", "false true")
    return ds


def netcdf_encoding(ds: xr.Dataset) -> dict:
    """`to_netcdf` encoding: no `_FillValue` on coordinates (they have no missing values)."""
    return {k: {"_FillValue": None} for k in ds.coords if ds[k].dtype.kind in "fc"}


def write_netcdf(ds: xr.Dataset, path) -> None:
    """`ds` as NetCDF-4 (h5netcdf), with `netcdf_encoding`."""
    ds.to_netcdf(path, engine="h5netcdf", encoding=netcdf_encoding(ds))


def csv_column(name: str, units: str | None) -> str:
    """The header of a CSV column: `name [unit]`, as in the time-series CSVs, or `name` alone
    where the variable has no unit (flags, booleans, an index)."""
    return f"{name} [{units}]" if units else name


def split_csv_column(header: str) -> tuple[str, str | None]:
    """`"freq [Hz]"` -> `("freq", "Hz")`, `"failed"` -> `("failed", None)`: the inverse of `csv_column`."""
    text = header.strip()
    if text.endswith("]") and " [" in text:
        name, _, unit = text[:-1].rpartition(" [")
        return name.strip(), unit.strip()
    return text, None


def write_csv(ds: xr.Dataset, path) -> None:
    """`ds` as one CSV table, a row per lane: the dimensions first, then the variables, each
    column headed `name [unit]` (`csv_column`)."""
    df = ds.to_dataframe().reset_index()
    df.columns = [csv_column(str(k), ds[k].attrs.get("units") if k in ds.variables else None) for k in df.columns]
    df.to_csv(path, index=False)


def describe(x) -> str:
    """A drag law, excitation or other Module as text for a file attribute."""
    if x is None:
        return "none"
    return repr(jax.tree_util.tree_map(lambda a: np.asarray(a).tolist(), x))


def status_attrs() -> dict:
    """CF-style flag attributes of an integer `status` variable (`LaneStatus` codes)."""
    return {
        "long_name": _LONG["status"],
        "flag_values": np.array(sorted(STATUS_CODES), np.int32),
        "flag_meanings": " ".join(STATUS_CODES[c][0] for c in sorted(STATUS_CODES)),
    }


def provenance(executor, devices: int | None = None) -> str:
    """How a batch was computed (executor, devices or workers, command line): JSON, kept in
    one attribute, outside the variables, so that two runs of the same batch compare
    `identical` once it is dropped."""
    if executor is None:
        n = len(jax.local_devices()) if devices is None else int(devices)
        info = {"executor": "local", "devices": n, "platform": jax.default_backend()}
    else:
        info = {"executor": f"{type(executor).__module__}.{type(executor).__name__}"}
        try:
            info["workers"] = len(executor.scheduler_info()["workers"])  # dask.distributed.Client
        except Exception:
            n = getattr(executor, "_max_workers", None)
            if n is not None:
                info["workers"] = int(n)
    info["command_line"] = " ".join(sys.argv)
    return json.dumps(info, sort_keys=True)


def stepping_attrs(plan, max_steps: int) -> dict:
    """The stepping options a batch ran with (a `rattlejax._stepping.StepPlan`, and the step
    limit it used), as file attributes: the same keys in every batch file."""
    return dict(
        method=plan.method,
        requested_method=plan.requested,
        tol="none" if plan.tol is None else float(plan.tol),
        rtol=float(plan.rtol),
        atol=float(plan.atol),
        dtmax_periods=float(plan.dtmax_periods),
        steps_per_period=float(plan.steps_per_period),
        dt_max="none" if plan.dt_max is None else float(plan.dt_max),
        max_steps=int(max_steps),
    )


def finish_batch_dataset(ds: xr.Dataset, *, plan, max_steps: int, drag, executor, devices, title: str, source: str):
    """The conventions every batch result (sweep, harvester map, sensor bank) shares, in
    place: its stepping options (`stepping_attrs`), the drag law as text (`describe`), how it
    was computed (`provenance`), `status` as CF flags, and the CF/software attributes of
    `describe_file`."""
    ds.attrs.update(stepping_attrs(plan, max_steps))
    ds.attrs["drag"] = describe(drag)
    ds.attrs["computed_with"] = provenance(executor, devices)
    if "status" in ds.variables:
        ds["status"].attrs.update(status_attrs())
    return describe_file(ds, title=title, source=source)


def sweep_key(meta: dict, leaves: dict, freqs, amp, y0, drag) -> str:
    """A hash of everything that determines a sweep's result and chunk layout."""
    h = hashlib.sha256()
    h.update(json.dumps(meta, sort_keys=True).encode())
    for k in sorted(leaves):
        h.update(k.encode())
        h.update(np.ascontiguousarray(leaves[k], np.float64).tobytes())
    for a in (freqs, amp, y0):
        h.update(np.ascontiguousarray(a, np.float64).tobytes())
    h.update(repr(jax.tree_util.tree_structure(drag)).encode())
    for leaf in jax.tree_util.tree_leaves(drag):
        h.update(np.ascontiguousarray(np.asarray(leaf), np.float64).tobytes())
    return h.hexdigest()[:32]


def build_dataset(
    flat,
    computed,
    batched,
    B,
    F,
    freqs,
    amp,
    leaves,
    meta,
    friction_limit,
    has_window,
    body_dim,
    body_coords,
    displacement_amplitude,
) -> xr.Dataset:
    """Arrange flat per-lane results (lane = body * F + freq) as an `xarray.Dataset`."""
    shape = (B, F) if batched else (F,)
    dims = (body_dim, "freq") if batched else ("freq",)

    def grid(a):
        return np.asarray(a).reshape(shape)

    status = np.where(computed, flat["status"], NOT_COMPUTED).astype(np.int32)
    failed = status != 0
    spin_t1 = np.where(failed, np.nan, flat["spin_t1"])
    spin = np.where(failed, np.nan, flat["spin_window"]) if has_window else spin_t1
    lift = computed & (flat["min_normal_force"] <= 0)
    invalid = lift.copy()
    if friction_limit is not None:
        invalid |= computed & (flat["max_friction_demand"] > friction_limit)
    data = {
        "spin": grid(spin),
        "spin_t1": grid(spin_t1),
        "status": grid(status),
        "failed": grid(failed),
        "num_steps": grid(flat["num_steps"]),
        "num_rejected_steps": grid(flat["num_rejected_steps"]),
        "peak_w1": grid(flat["peak_w1"]),
        "peak_w2": grid(flat["peak_w2"]),
        "min_normal_force": grid(flat["min_normal_force"]),
        "max_friction_demand": grid(flat["max_friction_demand"]),
        "lift_off": grid(lift),
        "invalid": grid(invalid),
    }
    ds = xr.Dataset({k: (dims, v) for k, v in data.items()})
    ds["accel_amplitude"] = ("freq", np.asarray(amp))
    if displacement_amplitude is not None:
        ds["displacement_amplitude"] = ("freq", np.broadcast_to(np.asarray(displacement_amplitude, float), (F,)))
    coords = {"freq": ("freq", freqs)}
    bdims = (body_dim,) if batched else ()

    def b(a):
        return (bdims, a if batched else a[0])

    coords["mass"] = b(leaves["mass"])
    for i in range(3):
        coords[f"a{i + 1}"] = b(leaves["semi_axes"][:, i])
        coords[f"I{i + 1}{i + 1}"] = b(leaves["principal_inertia"][:, i])
    coords["delta"] = b(leaves["delta"])
    coords["com_offset"] = b(leaves["com_offset"])
    if batched:
        if body_dim not in coords:  # else a body parameter (e.g. "delta") is the index itself
            coords[body_dim] = (body_dim, np.arange(B))
        for k, v in (body_coords or {}).items():
            coords[k] = (body_dim, np.asarray(v))
    ds = ds.assign_coords(coords)
    ds["status"].attrs.update(status_attrs())
    for k in list(ds.variables):
        if k == "status":
            continue
        if k in _UNITS:
            ds[k].attrs["units"] = _UNITS[k]
        if k in _LONG:
            ds[k].attrs["long_name"] = _LONG[k]
    ds.attrs.update({k: (json.dumps(v) if isinstance(v, (list, dict)) else v) for k, v in meta.items()})

    describe_file(
        ds,
        title="rattlejax resonance sweep: spin rate of a rattleback against base frequency",
        source="rattlejax.sweep",
    )
    ds.attrs["model"] = "Nanda, Singla & Karami (2016) rolling rattleback, platform a(t) = A cos(2 pi f t)"
    ds.attrs["excitation"] = "Sinusoid: platform acceleration A cos(2 pi f t), A = accel_amplitude, f = freq"
    return ds
