"""`rattlejax identify`: body parameters from reported eigenvalues (with rounding intervals), or
from a record of measured motion (`--motion`, with 95 % intervals)."""

from __future__ import annotations

import json
import math
import re

import rattlejax as rj

from . import _common as c

# The paper's numbers (section 4.3) and the starting points of docs/presets.md.
_PAPER = {
    "I": {
        "rest": "63.225,7.24",
        "spin": ["0.5"],
        "spin_eig": ["-.4558+63.226j,.006+7.246j"],
        "table": None,
        "start": {"mass": 7e-4, "a1": 4.7e-2, "a2": 1.0e-2, "a3": 1.0e-2, "delta": 0.2},
        "free": "a2,a3,delta",
        "inertia": "solid_ellipsoid",
        "what": "Rattleback-I: six printed eigenvalue parts, table start (a2 = a3 = 1.0e-2 m), delta guess 0.2 rad",
    },
    "II": {
        "rest": "10.62,1.203",
        "spin": [],
        "spin_eig": [],
        "table": None,
        "start": {"mass": 4.5, "a1": 0.845, "a2": 0.268, "a3": 0.259, "delta": 0.1638, "com_offset": 0.0},
        "free": "delta,com_offset",
        "inertia": "solid_ellipsoid",
        "what": "Rattleback-II: rest eigenvalues, table axes, delta and centre-of-mass offset h free",
    },
}

_COMPLEX = re.compile(
    r"^\s*([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)\s*([+-])\s*((?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)\s*[jJ]\s*$"
)


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "identify",
        help="fit body parameters to reported eigenvalues, or to a measured motion record (--motion)",
        description="Least-squares identification of rattleback parameters. From printed eigenvalues (paper "
        "section 4.3): residuals are scaled by half a unit of each number's last printed digit, so type the "
        "numbers exactly as printed (trailing zeros count). From a record of measured motion (--motion "
        "record.csv|.nc with time [s] and any of w1..w3 [rad/s], u1..u3 [1], spin [rad/s]): body, drag, "
        "initial state and sensor nuisances by multiple shooting, with 95 %% intervals and the parameters "
        "the record cannot pin down. Eigenvalues in 1/s (rad/s), spin in rad/s, lengths in m, mass in kg, "
        "delta in rad. The starting point is the body named by --preset/--body/explicit options (default "
        "paper-I), overridden by --start.",
    )
    p.add_argument(
        "--paper",
        metavar="I|II",
        help="reproduce the identification of docs/presets.md for the "
        "paper's Rattleback-I or -II (other options override its observations, start and free set)",
    )
    p.add_argument(
        "--rest",
        metavar="W1[,W2]",
        help="|Im lambda| of the oscillatory modes at upright rest, in "
        "rad/s, as printed, coupled mode first (see --order), e.g. 63.225,7.24",
    )
    p.add_argument(
        "--spin",
        action="append",
        default=None,
        metavar="N",
        help="spin rate n in rad/s of an upright linearisation state (repeat for several spins)",
    )
    p.add_argument(
        "--spin-eig",
        action="append",
        default=None,
        metavar="Z1[,Z2]",
        help="eigenvalues at the matching --spin, as printed complex numbers, coupled first, e.g. "
        "--spin-eig=-0.4558+63.226j,0.006+7.246j (use '=' when it starts with '-')",
    )
    p.add_argument(
        "--table",
        metavar="NAME=VALUE,...",
        help="table entries fitted as observations with their printed precision, e.g. a2=0.268,a3=0.259",
    )
    p.add_argument(
        "--order",
        default="coupled",
        help="what the first/second value of --rest and --spin-eig "
        "are: 'coupled' (coupled, uncoupled) or 'fast' (fast, slow) (default %(default)s)",
    )
    p.add_argument("--inertia", help="parametrisation: solid_ellipsoid (default), semi_ellipsoid or principal")
    p.add_argument(
        "--free",
        metavar="P1,P2,...",
        help="parameters to fit, from mass, a1, a2, a3, delta, com_offset, I11, I22, I33 (default a2,a3,delta)",
    )
    p.add_argument(
        "--start",
        metavar="NAME=VALUE,...",
        help="starting guesses / fixed values overriding the body's, e.g. a2=0.01,a3=0.01,delta=0.2 (SI units)",
    )
    p.add_argument(
        "--predict",
        metavar="ID,...",
        help="observations to report as predictions instead of fitting "
        "them, by the ids the output lists (e.g. n0.5-c-im,n0.5-u-re)",
    )
    p.add_argument("--g", type=float, default=rj.G, help="gravity in m/s^2 (default %(default)s)")
    m = p.add_argument_group("from a motion record (--motion)")
    m.add_argument(
        "--motion",
        metavar="RECORD",
        help="fit to this record of measured motion (.csv with a units header, or .nc) instead of eigenvalues; "
        "--free then names body parameters, drag coefficients (dv1..dw3), y0, gyro_bias, time_offset",
    )
    m.add_argument(
        "--noise",
        metavar="VAR=STD,...",
        help="standard deviation of each recorded variable's noise, e.g. w=0.02,u=0.005 (w: w1..w3 in rad/s, "
        "u: u1..u3; or by name, w1=0.02,...); required with --motion",
    )
    m.add_argument(
        "--y0",
        metavar="W1,W2,W3,U1,U2,U3",
        help="initial state at the record's first time (default: its first sample; the starting guess when y0 is free)",
    )
    m.add_argument(
        "--platform-accel",
        type=float,
        default=0.0,
        metavar="A",
        help="acceleration amplitude (m/s^2) of the platform during the record (default %(default)s: at rest; "
        "the recorded platform has no paper default, unlike --accel of the other commands)",
    )
    m.add_argument("--platform-freq", type=float, metavar="F", help="frequency (Hz) of the platform during the record")
    c.add_drag_option(m)
    m.add_argument(
        "--segment", type=float, help="shooting segment in s (default 2.5 periods of the fastest rocking mode)"
    )
    m.add_argument("--rtol", type=float, default=1e-9, help="integration tolerance (default %(default)s)")
    m.add_argument("--plot", metavar="PNG", help="draw the measured against the fitted motion to this .png")
    c.add_out_option(p, "write the identified body (readable by --body) and the fit to this file (.json)", None)
    c.add_json_option(p)
    c.add_quiet_option(p)
    c.add_body_options(p)
    p.set_defaults(func=run)


def _split_complex(text: str, opt: str) -> tuple[str, str]:
    """`"-0.4558+63.226j"` -> ("-0.4558", "63.226"), keeping the printed digits."""
    m = _COMPLEX.match(text)
    if not m:
        raise ValueError(f"{opt}: {text!r} is not a complex number written as RE+IMj (e.g. -0.4558+63.226j)")
    re_s, sign, im_s = m.groups()
    return re_s, ("-" if sign == "-" else "") + im_s


def _key_values(text: str, opt: str) -> dict[str, str]:
    out = {}
    for item in text.split(","):
        if "=" not in item:
            raise ValueError(f"{opt} must be NAME=VALUE pairs separated by commas, got {item!r}")
        k, v = (s.strip() for s in item.split("=", 1))
        out[k] = v
    return out


def _finite(text: str, opt: str) -> float:
    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if not math.isfinite(v):
        raise ValueError(f"{opt} must be a finite number, got {text!r}")
    return v


def _observations(args, preset):
    """(id, Observation) pairs from the options (or the --paper defaults)."""
    PARAMETER_NAMES = rj.IDENTIFY_PARAMETERS
    eigenvalue, table = rj.eigenvalue_observation, rj.table_observation
    if args.order not in ("coupled", "fast"):
        raise ValueError(f"--order must be 'coupled' or 'fast', got {args.order!r}")
    first, second = ("coupled", "uncoupled") if args.order == "coupled" else ("fast", "slow")
    tag = {first: "c", second: "u"} if args.order == "coupled" else {first: "f", second: "s"}
    obs = []
    rest = args.rest if args.rest is not None else (preset or {}).get("rest")
    if rest:
        vals = [s.strip() for s in rest.split(",")]
        if not 1 <= len(vals) <= 2:
            raise ValueError(f"--rest takes one or two values (rad/s), got {rest!r}")
        for v, mode in zip(vals, (first, second)):
            if _finite(v, "--rest") <= 0:
                raise ValueError(f"--rest values are |Im lambda| > 0 in rad/s, got {v!r}")
            obs.append((f"rest-{tag[mode]}", eigenvalue(v, mode, "imag", 0.0, f"rest {mode} |Im| (rad/s)")))
    spins = args.spin if args.spin is not None else (preset or {}).get("spin", [])
    eigs = args.spin_eig if args.spin_eig is not None else (preset or {}).get("spin_eig", [])
    if len(spins) != len(eigs):
        raise ValueError(f"each --spin needs one --spin-eig (got {len(spins)} --spin and {len(eigs)} --spin-eig)")
    for n_text, eig_text in zip(spins, eigs):
        n = _finite(n_text, "--spin")
        if n == 0.0:
            raise ValueError("--spin must be nonzero (rest eigenvalues go in --rest)")
        zs = [s.strip() for s in eig_text.split(",")]
        if not 1 <= len(zs) <= 2:
            raise ValueError(f"--spin-eig takes one or two complex numbers, got {eig_text!r}")
        for z, mode in zip(zs, (first, second)):
            re_s, im_s = _split_complex(z, "--spin-eig")
            if float(im_s) <= 0:
                raise ValueError(f"--spin-eig: give the eigenvalue with positive imaginary part, got {z!r}")
            for part, text in (("re", re_s), ("im", im_s)):
                full = "real" if part == "re" else "imag"
                obs.append((f"n{n:g}-{tag[mode]}-{part}", eigenvalue(text, mode, full, n, f"n={n:g} {mode} {full}")))
    tab = args.table if args.table is not None else (preset or {}).get("table")
    if tab:
        for k, v in _key_values(tab, "--table").items():
            if k not in PARAMETER_NAMES:
                raise ValueError(f"--table: unknown parameter {k!r}; valid: {', '.join(PARAMETER_NAMES)}")
            _finite(v, "--table")
            obs.append((f"table-{k}", table(k, v, f"table {k}")))
    if not obs:
        raise ValueError("no observations: give --paper I|II, or --rest and/or --spin/--spin-eig and/or --table")
    return obs


def _start(args, preset, inertia):
    PARAMETER_NAMES = rj.IDENTIFY_PARAMETERS
    if preset is not None and not (
        args.body or args.mass is not None or args.semi_axes or args.delta is not None or args.com_offset is not None
    ):
        start = dict(preset["start"])
    else:
        body = c.body_from_args(args)
        a = [float(x) for x in body.semi_axes]
        start = {
            "mass": float(body.mass),
            "a1": a[0],
            "a2": a[1],
            "a3": a[2],
            "delta": float(body.delta),
            "com_offset": float(body.com_offset),
        }
        if inertia == "principal":
            start.update(zip(("I11", "I22", "I33"), (float(x) for x in body.principal_inertia)))
    if args.start:
        for k, v in _key_values(args.start, "--start").items():
            if k not in PARAMETER_NAMES:
                raise ValueError(f"--start: unknown parameter {k!r}; valid: {', '.join(PARAMETER_NAMES)}")
            start[k] = _finite(v, "--start")
    return start


def _noise(text: str | None, record) -> dict:
    if not text:
        raise ValueError("--noise is required with --motion, e.g. --noise w=0.02,u=0.005 (standard deviations)")
    out = {}
    for k, v in _key_values(text, "--noise").items():
        value = _finite(v, "--noise")
        names = [f"{k}{i}" for i in (1, 2, 3)] if k in ("w", "u") else [k]
        for n in names:
            if n in record:
                out[n] = value
            elif k not in ("w", "u"):
                raise ValueError(
                    f"--noise names {n!r}, which the record does not hold; it has "
                    f"{', '.join(v for v in rj.MOTION_VARIABLES if v in record)}"
                )
    return out


def _strict(x):
    """`x` with every non-finite float as None (strict JSON)."""
    if isinstance(x, dict):
        return {k: _strict(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_strict(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def _run_motion(args) -> int:
    c.require(
        not (args.paper or args.rest or args.spin or args.spin_eig or args.table or args.predict),
        "--motion fits a record; --paper, --rest, --spin, --spin-eig, --table and --predict are for eigenvalues",
    )
    if not (math.isfinite(args.g) and args.g > 0):
        raise ValueError(f"--g must be > 0 m/s^2, got {args.g!r}")
    A, f = args.platform_accel, args.platform_freq
    c.require(math.isfinite(A) and A >= 0, f"--platform-accel must be >= 0 m/s^2, got {A!r}")
    base = None
    if A > 0:
        c.require(f is not None, "--platform-accel needs --platform-freq (Hz)")
        c.positive(f, "--platform-freq", "Hz")
        base = rj.Sinusoid(A, f)
    if args.plot:
        c.require(args.plot.lower().endswith(".png"), f"--plot must end in .png, got {args.plot!r}")
    if args.out:
        c.out_path("identify", args, (".json",))
    record = rj.read_motion_record(args.motion)
    noise = _noise(args.noise, record)
    # the body named by --preset/--body/explicit options, with --start's values over it
    body = rj.body_from_parameters(_start(args, None, "principal"), "principal")
    y0 = None
    if args.y0:
        y0 = c.parse_floats(args.y0, "--y0", 6)
    free = args.free or "delta,com_offset,y0"
    inertia = args.inertia or "principal"
    with c.phase(args, f"identify: fitting {free} to {args.motion} (compiling on a first run)"):
        fit = rj.identify_motion(
            record,
            body,
            free=free,
            noise=noise,
            y0=y0,
            base=base,
            drag=c.drag_from_args(args),
            inertia=inertia,
            g=args.g,
            segment=args.segment,
            rtol=args.rtol,
            progress=not args.quiet,
        )
    out = {
        "motion": args.motion,
        "inertia": inertia,
        "free": list(fit.params),
        "parameters": fit.params,
        "interval_95": {k: list(v) for k, v in fit.intervals.items()},
        "std": fit.std,
        "units": fit.units,
        "unidentifiable": [list(g) for g in fit.unidentifiable],
        "unidentifiable_reasons": list(fit.unidentifiable_reasons),
        "rms_normalised": fit.rms_normalised,
        "integration_error": fit.integration_error,
        "converged": fit.converged,
        "y0": [float(x) for x in fit.y0],
        "drag": None if fit.drag is None else rj.drag_coefficients(fit.drag),
        "body": rj.body_to_dict(fit.body),
    }
    out = _strict(out)
    if args.out:
        c.make_parent(args.out)
        with open(args.out, "w") as f:
            json.dump(out, f, indent=2)
    plot = None
    if args.plot:
        plot = str(fit.plot(args.plot))
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(fit)
    for path, what in ((args.out, f" (use it with --body {args.out})"), (plot, "")):
        if path:
            c.say(args, f"wrote {path}{what}") if args.json else print(f"wrote {path}{what}")
    return 0


def run(args) -> int:
    if args.motion:
        return _run_motion(args)
    for opt in ("noise", "y0", "segment", "plot", "platform_freq"):
        c.require(getattr(args, opt) is None, f"--{opt.replace('_', '-')} belongs to --motion")
    c.require(args.platform_accel == 0.0 and args.drag == "none", "--platform-accel and --drag belong to --motion")
    INERTIA_MODELS, PARAMETER_NAMES = rj.INERTIA_MODELS, rj.IDENTIFY_PARAMETERS

    preset = None
    if args.paper is not None:
        key = args.paper.strip().upper()
        if key not in _PAPER:
            raise ValueError(f"--paper must be I or II, got {args.paper!r}")
        preset = _PAPER[key]
    if not (math.isfinite(args.g) and args.g > 0):
        raise ValueError(f"--g must be > 0 m/s^2, got {args.g!r}")
    inertia = args.inertia or (preset or {}).get("inertia", "solid_ellipsoid")
    if inertia not in INERTIA_MODELS:
        raise ValueError(f"--inertia must be one of {', '.join(INERTIA_MODELS)}, got {inertia!r}")
    free = tuple(s.strip() for s in (args.free or (preset or {}).get("free", "a2,a3,delta")).split(","))
    for k in free:
        if k not in PARAMETER_NAMES:
            raise ValueError(f"--free: unknown parameter {k!r}; valid: {', '.join(PARAMETER_NAMES)}")
    if len(set(free)) != len(free):
        raise ValueError(f"--free names a parameter twice: {','.join(free)}")
    obs = _observations(args, preset)
    ids = [i for i, _ in obs]
    pred_ids = [s.strip() for s in args.predict.split(",")] if args.predict else []
    for i in pred_ids:
        if i not in ids:
            raise ValueError(f"--predict: no observation {i!r}; the observations are {', '.join(ids)}")
    fit = [(i, o) for i, o in obs if i not in pred_ids]
    pred = [(i, o) for i, o in obs if i in pred_ids]
    if not fit:
        raise ValueError("--predict leaves no observation to fit")
    start = _start(args, preset, inertia)
    if args.out:
        c.out_path("identify", args, (".json",))
    with c.phase(args, f"identify: fitting {', '.join(free)} to {len(fit)} observations (compiling on a first run)"):
        res = rj.identify([o for _, o in fit], free, start, predict=[o for _, o in pred], inertia=inertia, g=args.g)

    def row(i, o, v, r):
        return {
            "id": i,
            "what": o.describe(),
            "printed": o.value,
            "half_width": o.half_width,
            "model": v,
            "r": r,
            "within_rounding": abs(r) <= 1.0,
        }

    out = {
        "paper": None if preset is None else args.paper.strip().upper(),
        "inertia": inertia,
        "free": list(free),
        "start": start,
        "parameters": res.parameters,
        "interval": {k: list(res.interval[k]) for k in free},
        "interval_check": res.interval_check,
        "consistent": res.consistent,
        "converged": res.converged,
        "label_consistent": res.label_consistent,
        "coupled_is_fast": res.coupled_is_fast,
        "n_fitted": res.n_fitted,
        "n_free": res.n_free,
        "n_predicted": len(res.predicted),
        "fitted": [row(i, *t) for (i, _), t in zip(fit, res.fitted)],
        "predicted": [row(i, *t) for (i, _), t in zip(pred, res.predicted)],
        "body": rj.body_to_dict(res.body),
        "units": "SI: kg, m, rad, kg m^2; eigenvalues 1/s; r in half-units of the last printed digit",
    }
    if args.out:
        c.make_parent(args.out)
        with open(args.out, "w") as f:
            json.dump(out, f, indent=2)
    if args.json:
        print(json.dumps(out, indent=2))
        if args.out:
            c.say(args, f"wrote {args.out} (use it with --body {args.out})")
        return 0
    if preset is not None:
        print(preset["what"])
    print(
        f"inertia model {inertia}; free {', '.join(free)}; {res.n_fitted} fitted numbers "
        f"({res.n_fitted - res.n_free} beyond the {res.n_free} free parameters), {len(res.predicted)} predicted"
    )
    print(
        f"consistent (every fitted number rounds to its printed value): {res.consistent}; converged: {res.converged}"
        + ("" if res.label_consistent else "; WARNING: the identified body labels its modes differently")
    )
    print("parameter       value            interval (all fitted numbers within their rounding)")
    for k in free:
        lo, hi = res.interval[k]
        print(f"  {k:10s} {res.parameters[k]:.8g}   [{lo:.8g}, {hi:.8g}]")
    for title, rows in (("fitted", out["fitted"]), ("predicted", out["predicted"])):
        for d in rows:
            ok = "ok" if d["within_rounding"] else "OUTSIDE rounding"
            print(
                f"  {title:9s} {d['id']:12s} {d['what']:30s} printed {d['printed']:<9g} model {d['model']:<11.6g} "
                f"r={d['r']:+.3f} {ok}"
            )
    print(f"interval ends checked with the nonlinear model: max |r| = {res.interval_check:.3f} (about 1 expected)")
    if args.out:
        print(f"wrote {args.out} (use it with --body {args.out})")
    return 0
