"""`rattlejax sweep`: spin resonance over a frequency range (and optionally a body parameter)."""

from __future__ import annotations

import math

import rattlejax as rj

from . import _common as c
from ._plot import accuracy_summary, status_counts

PARAMS = ("delta", "a1", "a2", "a3", "com_offset", "mass")


def _executor(args):
    """The Dask client named by --dask-workers / --scheduler (and how to close it), or ("auto",
    no-op): the sweep's default (local worker processes for a large sweep, `RATTLEJAX_WORKERS`)."""
    if args.dask_workers is None and args.scheduler is None:
        return "auto", lambda: None
    if args.dask_workers is not None and args.scheduler is not None:
        raise ValueError(
            "give --dask-workers N (a local Dask cluster) or --scheduler ADDRESS (an existing one), not both"
        )
    if args.dask_workers is not None and args.dask_workers < 1:
        raise ValueError(f"--dask-workers must be >= 1, got {args.dask_workers}")
    try:
        import distributed
    except ImportError:
        raise ValueError("--dask-workers/--scheduler need Dask: pip install 'rattlejax[cluster]'") from None
    if args.scheduler is not None:
        try:
            client = distributed.Client(args.scheduler, timeout=30)
        except OSError as e:
            raise ValueError(f"--scheduler {args.scheduler}: cannot reach the Dask scheduler ({e})") from None
        return client, client.close
    cluster = distributed.LocalCluster(
        n_workers=args.dask_workers, threads_per_worker=1, processes=True, dashboard_address=None
    )
    client = distributed.Client(cluster)

    def close():
        client.close()
        cluster.close()

    return client, close


def register(sub) -> None:
    p = sub.add_parser(
        "sweep",
        help="spin at t1 over a range of platform frequencies (Hz); NetCDF/CSV output, resumable",
        description="Sweep the platform frequency (Hz) and optionally one body parameter; SI units. A NetCDF "
        "output is written chunk by chunk: an interrupted sweep, rerun with the same arguments, resumes.",
    )
    c.add_body_options(p)
    g = p.add_argument_group("frequencies and platform")
    g.add_argument("--fmin", type=float, default=0.5, help="lowest platform frequency in Hz (default %(default)s)")
    g.add_argument("--fmax", type=float, default=38.0, help="highest platform frequency in Hz (default %(default)s)")
    c.add_n_freq_option(g, 1024)
    c.add_accel_option(g)
    c.add_displacement_option(g)
    c.add_drag_option(g)
    g = p.add_argument_group("read-out and solver")
    g.add_argument("--t1", type=float, default=10.0, help="horizon and read-out time in s (default %(default)s)")
    g.add_argument("--window", metavar="TA,TB", help="average the spin over [TA, TB] s instead")
    g.add_argument(
        "--method",
        default="auto",
        help="auto (the fastest method that meets --tol), dopri8|tsit5|dopri5 (adaptive) or "
        "rk4|fixed-tsit5|fixed-dopri5|fixed-dopri8 (default %(default)s)",
    )
    g.add_argument(
        "--tol",
        type=float,
        help="target spin error in rad/s (default 1e-6 with --method auto, which picks its steps from it; "
        "any method: lanes whose error estimate exceeds it are refined, the rest flagged)",
    )
    g.add_argument(
        "--lyapunov",
        action="store_true",
        help="compute the finite-time Lyapunov exponent on every lane (default: on the lanes that need refining)",
    )
    g.add_argument(
        "--rtol", type=float, default=1e-8, help="adaptive methods: relative tolerance (default %(default)s)"
    )
    g.add_argument(
        "--atol",
        type=float,
        default=1e-10,
        help="adaptive methods: absolute tolerance, rad/s and 1 (default %(default)s)",
    )
    g.add_argument(
        "--steps-per-period",
        type=float,
        help="fixed-step methods: steps per period of max(platform frequency, fastest body mode) (default per method)",
    )
    g.add_argument(
        "--friction-limit",
        type=float,
        help="flag lanes needing a friction coefficient (dimensionless) above this as invalid",
    )
    g = p.add_argument_group(
        "where to run",
        "By default on this machine: a sweep of 10 million lane-steps or more runs in local worker "
        "processes, one per core (the environment variable RATTLEJAX_WORKERS=N sets their number, 1 "
        "none), a smaller one in this process. --dask-workers or --scheduler run it on Dask instead.",
    )
    g.add_argument(
        "--dask-workers",
        dest="dask_workers",
        type=int,
        metavar="N",
        help="start a local Dask cluster of N worker processes on this machine and run the chunks there",
    )
    c.deprecated_alias(g, "--workers", new="--dask-workers", dest="dask_workers", type=int)
    g.add_argument(
        "--scheduler", metavar="ADDRESS", help="run the chunks on an existing Dask scheduler, e.g. tcp://HOST:8786"
    )
    g = p.add_argument_group("second axis: a body parameter")
    g.add_argument("--param", choices=PARAMS, help="sweep this body parameter too (solid ellipsoid rebuilt per value)")
    g.add_argument("--pmin", type=float, help="lowest value of --param (SI)")
    g.add_argument("--pmax", type=float, help="highest value of --param (SI)")
    g.add_argument(
        "--n-param", dest="n_param", type=int, default=16, help="number of --param values (default %(default)s)"
    )
    c.deprecated_alias(g, "--nparam", new="--n-param", dest="n_param", type=int)
    g = p.add_argument_group("output")
    g.add_argument("--chunk-size", type=int, default=256, help="lanes per compiled chunk (default %(default)s)")
    c.add_out_option(g, "sweep file: .nc (resumable NetCDF) or .csv", "out/sweep-<hash of the arguments>.nc")
    c.add_json_option(g)
    g.add_argument("--no-resume", action="store_true", help="recompute even if finished chunks exist")
    c.add_quiet_option(g)
    p.set_defaults(func=run, datasets=True)


def param_batch(body, name: str, values):
    """A batch of solid ellipsoids equal to `body` except for `name` (SI values)."""
    import numpy as np

    values = np.asarray(values, np.float64)
    n = values.size
    mass = np.full(n, float(body.mass))
    axes = np.tile(np.asarray(body.semi_axes, np.float64), (n, 1))
    delta = np.full(n, float(body.delta))
    h = np.full(n, float(body.com_offset))
    if name == "mass":
        mass = values
    elif name in ("a1", "a2", "a3"):
        axes[:, int(name[1]) - 1] = values
    elif name == "delta":
        delta = values
    elif name == "com_offset":
        h = values
    else:
        raise ValueError(f"--param must be one of {', '.join(PARAMS)}; got {name!r}")
    return rj.Rattleback.solid_ellipsoid(mass, axes, delta, h)


def _check(args) -> None:
    c.check_body_args(args)
    c.require(args.n_freq >= 1, f"--n-freq must be >= 1, got {args.n_freq}")
    c.require(
        math.isfinite(args.fmin) and math.isfinite(args.fmax) and 0 < args.fmin <= args.fmax,
        f"need 0 < --fmin <= --fmax (Hz), got {args.fmin}, {args.fmax}",
    )
    c.require(math.isfinite(args.accel) and args.accel >= 0, f"--accel must be >= 0 m/s^2, got {args.accel!r}")
    c.positive(args.t1, "--t1", "s")
    c.require(args.chunk_size >= 1, f"--chunk-size must be >= 1, got {args.chunk_size}")
    if args.window:
        ta, tb = c.parse_floats(args.window, "--window", 2, "s (TA,TB)")
        c.require(0 <= ta < tb <= args.t1, f"--window needs 0 <= TA < TB <= --t1 (s), got {args.window!r}")
    if args.param:
        c.require(
            args.pmin is not None and args.pmax is not None and args.n_param >= 1,
            "--param needs --pmin, --pmax and --n-param >= 1",
        )
    c.out_path("sweep", args, (".nc", ".csv"))


def _rephrase(e: ValueError) -> ValueError:
    """Speak of CLI flags: the library asks for `resume=False`, the command line has --no-resume."""
    msg = str(e)
    if "resume=False" in msg:
        msg = msg.replace("pass resume=False", "pass --no-resume").replace("resume=False", "--no-resume")
        return ValueError(msg)
    return e


def run(args) -> int:
    with c.json_output(args) as emit:
        return _run(args, emit)


def _run(args, emit) -> int:
    _check(args)
    import numpy as np

    out = c.out_path("sweep", args, (".nc", ".csv"))
    body = c.body_from_args(args)
    freqs = np.linspace(args.fmin, args.fmax, args.n_freq)
    if args.param:
        body = param_batch(body, args.param, np.linspace(args.pmin, args.pmax, args.n_param))
    window = tuple(c.parse_floats(args.window, "--window", 2, "s (TA,TB)")) if args.window else None
    c.make_parent(out)
    args.resume_dir = out + ".parts"  # what an interruption keeps (see main)
    executor, close = _executor(args)
    try:
        ds = rj.sweep(
            body,
            freqs,
            accel_amplitude=args.accel,
            displacement_amplitude=args.displacement,
            t1=args.t1,
            window=window,
            drag=c.drag_from_args(args),
            method=args.method,
            tol=args.tol,
            rtol=args.rtol,
            atol=args.atol,
            steps_per_period=args.steps_per_period,
            friction_limit=args.friction_limit,
            chunk_size=args.chunk_size,
            output=out,
            resume=not args.no_resume,
            progress=not args.quiet,
            body_dim=args.param or "body",
            executor=executor,
            lyapunov=args.lyapunov,
        )
    except (OSError, ValueError) as e:
        unreadable = "xarray's currently installed IO backends" in str(e) or (
            isinstance(e, OSError)
            and not isinstance(e, (FileNotFoundError, PermissionError, IsADirectoryError, NotADirectoryError))
        )
        if not unreadable:
            raise _rephrase(e) if isinstance(e, ValueError) else e  # noqa: B904 - the user's error itself
        why = "neither NetCDF nor CSV" if isinstance(e, ValueError) else c.one_line(e)
        raise ValueError(
            f"an earlier output of this sweep could not be read ({why}); delete {out!r} and {out + '.parts'!r} "
            "or rerun with --no-resume"
        ) from e
    finally:
        close()
    label = c.body_label(args) + (f", {args.param} from {args.pmin:g} to {args.pmax:g}" if args.param else "")
    recorded = ds.attrs.get("body_label") == label  # a rerun of a finished sweep: nothing to write
    ds.attrs["body_label"] = label
    if out.lower().endswith(".nc") and not recorded:  # record which body the user named (its numbers are there)
        import h5py

        with h5py.File(out, "r+") as f:
            f.attrs["body_label"] = label
    spin = np.asarray(ds.spin.values)
    n_failed, n_invalid = int(ds.failed.sum()), int(ds.invalid.sum())
    emit(_json_result(ds, out, label))
    print(f"{spin.size} lanes: {status_counts(ds)}; {n_invalid} invalid")
    print(accuracy_summary(ds))
    if not np.isfinite(spin).any():
        print(f"all {spin.size} lanes failed -> {out}")
    elif spin.ndim == 1:
        i = int(np.nanargmax(spin))
        print(
            f"peak spin {spin[i]:.4g} rad/s at {float(ds.freq[i]):.4g} Hz "
            f"({n_failed} failed, {n_invalid} invalid lanes) -> {out}"
        )
    else:
        print(
            f"max spin {np.nanmax(spin):.4g} rad/s over {spin.size} lanes "
            f"({n_failed} failed, {n_invalid} invalid) -> {out}"
        )
    return 0


def _json_result(ds, out: str, label: str) -> dict:
    """What `rattlejax sweep --json` prints: the file, the counts, the accuracy and the curve
    (1-D sweeps; a body-parameter grid gives its peak only)."""
    import numpy as np

    spin = np.asarray(ds.spin.values, np.float64)
    res = {
        "out": out,
        "body": label,
        "lanes": int(spin.size),
        "failed": int(ds.failed.sum()),
        "invalid": int(ds.invalid.sum()),
        "tol": ds.attrs.get("tol"),
        "accuracy": {
            name: int((np.asarray(ds["accuracy"].values) == code).sum())
            for code, name in zip(
                np.asarray(ds["accuracy"].attrs["flag_values"]).tolist(),
                str(ds["accuracy"].attrs["flag_meanings"]).split(),
            )
        }
        if "accuracy" in ds
        else None,
        "largest_spin_error": c.finite_or_none(np.nanmax(ds.spin_error.values))
        if "spin_error" in ds and np.isfinite(ds.spin_error.values).any()
        else None,
    }
    if np.isfinite(spin).any():
        k = np.unravel_index(int(np.nanargmax(spin)), spin.shape)
        res["peak"] = {"spin": float(spin[k]), "freq_hz": float(ds.freq.values[k[-1]])}
    if spin.ndim == 1:
        res["freq_hz"] = c.json_list(ds.freq.values)
        res["spin"] = c.json_list(spin)
        if "spin_error" in ds:
            res["spin_error"] = c.json_list(ds.spin_error.values)
    return res
