"""`rattlejax sweep`: spin resonance over a frequency range (and optionally a body parameter)."""

from __future__ import annotations

import os

import numpy as np


def register(sub) -> None:
    from ._cli_common import add_body_options

    p = sub.add_parser(
        "sweep",
        help="spin at t1 over a range of base frequencies (Hz); NetCDF/CSV output, resumable",
        description="Sweep the base frequency (Hz) and optionally one body parameter; SI units.",
    )
    add_body_options(p)
    p.add_argument("--fmin", type=float, default=0.5, help="lowest base frequency in Hz (default 0.5)")
    p.add_argument("--fmax", type=float, default=38.0, help="highest base frequency in Hz (default 38)")
    p.add_argument("--nfreq", "--n-freq", dest="nfreq", type=int, default=1024, help="number of frequencies (default 1024)")
    p.add_argument("--accel", type=float, default=3.0, help="base acceleration amplitude in m/s^2 (default 3)")
    p.add_argument("--displacement", type=float, help="base displacement amplitude in m (instead of --accel)")
    p.add_argument("--t1", type=float, default=10.0, help="horizon and read-out time in s (default 10)")
    p.add_argument("--window", metavar="TA,TB", help="average the spin over [TA, TB] s instead")
    p.add_argument("--drag", choices=("none", "cgs", "mixed", "si"), default="none",
                   help="paper drag: none (conservative, default), cgs, mixed or si reading of its table "
                        "(see rattlejax.paper_drag, docs/paper_errata.md)")
    p.add_argument("--method", default="fixed-dopri8",
                   help="dopri8|tsit5|dopri5 (adaptive) or rk4|fixed-tsit5|fixed-dopri8 (default fixed-dopri8)")
    p.add_argument("--rtol", type=float, default=1e-8, help="adaptive methods: relative tolerance (default 1e-8)")
    p.add_argument("--atol", type=float, default=1e-10, help="adaptive methods: absolute tolerance, rad/s and 1 (default 1e-10)")
    p.add_argument("--steps-per-period", type=float, help="fixed-step methods: steps per period of max(base frequency, fastest body mode) (default per method)")
    p.add_argument("--friction-limit", type=float, help="flag lanes needing a friction coefficient (dimensionless) above this as invalid")
    p.add_argument("--param", choices=("delta", "a1", "a2", "a3", "com_offset", "mass"),
                   help="second sweep axis: a body parameter (solid ellipsoid rebuilt per value)")
    p.add_argument("--pmin", type=float, help="lowest value of --param (SI)")
    p.add_argument("--pmax", type=float, help="highest value of --param (SI)")
    p.add_argument("--nparam", "--n-param", dest="nparam", type=int, default=16, help="number of --param values (default 16)")
    p.add_argument("--chunk-size", type=int, default=256, help="lanes per compiled chunk (default 256)")
    p.add_argument("--out", default="out/sweep.nc", help="output .nc (resumable) or .csv (default out/sweep.nc)")
    p.add_argument("--no-resume", action="store_true", help="recompute even if finished chunks exist")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def param_batch(body, name: str, values):
    """A batch of solid ellipsoids equal to `body` except for `name` (SI values)."""
    import jax.numpy as jnp

    from ._body import Rattleback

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
        raise ValueError(f"--param must be one of delta, a1, a2, a3, com_offset, mass; got {name!r}")
    return Rattleback.solid_ellipsoid(jnp.asarray(mass), jnp.asarray(axes), jnp.asarray(delta), jnp.asarray(h))


def run(args) -> int:
    from ._cli_common import body_from_args, parse_floats
    from ._dissipation import paper_drag
    from ._sweep import sweep

    if args.nfreq < 1:
        raise ValueError(f"--nfreq must be >= 1, got {args.nfreq}")
    if not 0 < args.fmin <= args.fmax:
        raise ValueError(f"need 0 < --fmin <= --fmax (Hz), got {args.fmin}, {args.fmax}")
    body = body_from_args(args)
    freqs = np.linspace(args.fmin, args.fmax, args.nfreq)
    coords = None
    if args.param:
        if args.pmin is None or args.pmax is None or args.nparam < 1:
            raise ValueError("--param needs --pmin, --pmax and --nparam >= 1")
        vals = np.linspace(args.pmin, args.pmax, args.nparam)
        body = param_batch(body, args.param, vals)
    window = None
    if args.window:
        window = tuple(parse_floats(args.window, "--window", 2, "s (TA,TB)"))
    drag = None if args.drag == "none" else paper_drag(args.drag)
    if os.path.dirname(args.out):
        os.makedirs(os.path.dirname(args.out), exist_ok=True)
    ds = sweep(
        body, freqs, accel_amplitude=args.accel, displacement_amplitude=args.displacement, t1=args.t1,
        window=window, drag=drag, method=args.method, rtol=args.rtol, atol=args.atol,
        steps_per_period=args.steps_per_period, friction_limit=args.friction_limit,
        chunk_size=args.chunk_size, output=args.out, resume=not args.no_resume, progress=not args.quiet,
        body_dim=args.param or "body", body_coords=coords,
    )
    spin = ds.spin
    if "freq" in spin.dims and spin.ndim == 1:
        i = int(np.nanargmax(spin.values))
        print(f"peak spin {float(spin[i]):.4g} rad/s at {float(ds.freq[i]):.4g} Hz "
              f"({int(ds.failed.sum())} failed, {int(ds.invalid.sum())} invalid lanes) -> {args.out}")
    else:
        print(f"max spin {float(spin.max()):.4g} rad/s over {spin.size} lanes "
              f"({int(ds.failed.sum())} failed, {int(ds.invalid.sum())} invalid) -> {args.out}")
    return 0
