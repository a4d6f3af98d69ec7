"""`rattlejax design`: a rattleback whose spin resonance sits at a target frequency (Hz), or
(`--objective power`) the harvester geometry and load that harvest most from a vibration."""

from __future__ import annotations

import json
import math
import sys

import rattlejax as rj

from . import _common as c


def register(sub) -> None:
    p = sub.add_parser(
        "design",
        help="inverse design: a buildable rattleback whose spin resonance is at --target-hz",
        description=(
            "Choose the free body parameters so that the predicted spin resonance 2 f_coupled "
            "(and, with --stage nonlinear, the simulated spin peak) is at the target frequency. "
            "The starting body is --preset/--body/explicit geometry. SI units, Hz."
        ),
    )
    p.add_argument("--target-hz", type=float, help="target base frequency in Hz (required unless --objective power)")
    p.add_argument(
        "--free",
        metavar="P1,P2,...",
        help="comma-separated free parameters among a1,a2,a3,delta,com_offset,mass (default a1,a2,delta; "
        "a2,a3,delta for --objective power, which keeps the length a1 and the mass)",
    )
    p.add_argument(
        "--stage",
        choices=("linear", "nonlinear"),
        default="linear",
        help="linear: predicted resonance only; nonlinear: also place the simulated peak (default %(default)s)",
    )
    p.add_argument(
        "--objective",
        choices=("peak", "spin", "bandwidth", "power"),
        default="peak",
        help="stage two: peak only, or also maximise the resonant spin or the resonance "
        "width with the peak kept at the target (spin/bandwidth imply --stage nonlinear); power: "
        "the harvester (geometry and load) that harvests most from --vibration or the sine "
        "--accel/--freq (rattlejax.design_harvester) (default %(default)s)",
    )
    p.add_argument(
        "--width-level",
        type=float,
        default=0.8,
        help="the bandwidth is the width at this fraction of the peak spin, in (0, 1) (default %(default)s: "
        "the short-horizon resonance is broad, its half-maximum region spans more than +-20%%)",
    )
    p.add_argument(
        "--amin", type=float, default=1e-3, help="lower bound of every free semi-axis in m (default %(default)s)"
    )
    p.add_argument(
        "--amax", type=float, default=0.5, help="upper bound of every free semi-axis in m (default %(default)s)"
    )
    p.add_argument(
        "--margin",
        type=float,
        default=0.02,
        help="stability margin: radii of curvature >= (1+margin) x centre-of-mass height (default %(default)s)",
    )
    p.add_argument("--density", type=float, help="solid of this density in kg/m^3 (mass follows the geometry)")
    p.add_argument("--starts", type=int, default=16, help="number of initial guesses, vmapped (default %(default)s)")
    c.add_accel_option(p)
    p.add_argument("--verify-t1", type=float, help="horizon of the verification sweep in s (default 120 periods)")
    p.add_argument("--no-verify", action="store_true", help="skip the verification sweep")
    c.add_quiet_option(p)
    g = p.add_argument_group("harvester (--objective power)")
    c.add_vibration_options(g)
    c.add_freq_option(g)
    g.add_argument(
        "--t1",
        type=float,
        default=20.0,
        help="length of the optimised run in s (default %(default)s; a short run can reward a transient that dies later)",
    )
    g.add_argument(
        "--t-avg",
        type=float,
        default=10.0,
        help="averaging window [t1 - t_avg, t1] of the mean power in s (default %(default)s)",
    )
    g.add_argument(
        "--offset",
        type=float,
        default=0.0,
        help="start of the optimised segment of the record in s (default %(default)s)",
    )
    g.add_argument("--load", type=float, help="fixed load coefficient c_e in N m s (default: co-optimised)")
    c.add_load_bounds_option(g, "the range of the co-optimised load")
    g.add_argument("--steps", type=int, default=30, help="gradient iterations (default %(default)s)")
    g.add_argument(
        "--tolerances",
        metavar="NAME=HALF_WIDTH,...",
        help="robust design over manufacturing tolerances of free parameters, SI units, e.g. "
        "a2=1e-4,a3=1e-4,delta=0.0087",
    )
    g.add_argument(
        "--samples",
        type=int,
        default=8,
        help="--tolerances: bodies averaged, the nominal one included (default %(default)s)",
    )
    g.add_argument(
        "--segments",
        metavar="OFFSETS",
        help="robust design over segments of the record starting at these times in s, e.g. 0,4,8",
    )
    g.add_argument(
        "--remeasure-t1",
        type=float,
        help="length of the independent re-measurement in s, averaged over its last two thirds "
        "(default max(5 x --t1, 60))",
    )
    c.add_out_option(p, "output JSON (.json; readable by --body)", "out/design-<hash of the arguments>.json")
    c.add_json_option(p)
    c.add_body_options(p)
    p.set_defaults(func=run, datasets=True)


def _width_text(width_hz: float, level: float) -> str:
    """The verification's resonance width in words (NaN: say why it is not resolved)."""
    if math.isfinite(width_hz):
        return f"width at {level:g} x peak {width_hz:.4g} Hz"
    return (
        f"width at {level:g} x peak not resolved on this grid (the spin stays above {level:g} x peak up to an "
        "end of the verification grid, or a lane beside the peak failed: raise --width-level)"
    )


def run(args) -> int:
    with c.json_output(args) as emit:
        return _run(args, emit)


def _run(args, emit) -> int:
    import numpy as np

    c.check_body_args(args)
    args.free = c.parameter_names(args.free, "--free")
    if args.objective == "power":
        return run_power(args, emit)
    c.require(args.target_hz is not None, "--target-hz is required (unless --objective power)")
    if args.free is None:
        args.free = "a1,a2,delta"
    c.positive(args.target_hz, "--target-hz", "Hz")
    c.require(
        math.isfinite(args.accel) and 0 < args.accel < rj.G,
        f"--accel must be in (0, g = {rj.G:g}) m/s^2 (the rolling model keeps contact), got {args.accel!r}",
    )
    c.require(0 < args.width_level < 1, f"--width-level must be in (0, 1), got {args.width_level!r}")
    c.require(args.starts >= 1, f"--starts must be >= 1, got {args.starts}")
    out_file = c.out_path("design", args, (".json",))
    if args.objective != "peak" and args.stage != "nonlinear":
        print(
            f"rattlejax: note: --objective {args.objective} acts on the simulated peak: running --stage nonlinear",
            file=sys.stderr,
        )
        args.stage = "nonlinear"
    init = c.body_from_args(args)
    cons = rj.DesignConstraints(
        a1=(args.amin, args.amax),
        a2=(args.amin, args.amax),
        a3=(args.amin, args.amax),
        stability_margin=args.margin,
        density=args.density,
    )
    with c.phase(
        args,
        f"design for {args.target_hz:g} Hz: {args.starts} starts, stage {args.stage} (compiling on a first run)",
    ):
        res = rj.design_for_resonance(
            args.target_hz,
            init,
            free=args.free,
            constraints=cons,
            n_starts=args.starts,
            stage=args.stage,
            nonlinear_options=_nonlinear_options(args),
        )
    designs = [(name, d.body, d.predicted_hz) for name, d in res.stages.items()]
    out = {
        "format": "rattlejax.design",
        "target_hz": args.target_hz,
        "free": c.public_parameter_names(res.free),
        "stage": args.stage,
        "objective": args.objective,
        "accel_amplitude": args.accel,
        "linear": {},
        "units": {"frequency": "Hz", "spin": "rad/s"},
    }
    print(
        f"target {args.target_hz:.6g} Hz, free: {', '.join(c.public_parameter_names(res.free))}, "
        f"{res.linear.report['n_converged']}"
        f"/{res.linear.report['n_starts']} starts converged"
    )
    # The simulated peak sits below the prediction; a widened resonance needs room above it.
    grid = np.linspace(0.7, 1.3 if args.objective == "bandwidth" else 1.1, 41) * args.target_hz
    for name, body, pred in designs:
        a = np.asarray(body.semi_axes)
        print(
            f"[{name}] a = ({a[0] * 1e3:.4f}, {a[1] * 1e3:.4f}, {a[2] * 1e3:.4f}) mm, delta = {float(body.delta):.5f} rad, "
            f"com_offset = {float(body.com_offset) * 1e3:.4f} mm, M = {float(body.mass) * 1e3:.4g} g"
        )
        print(f"[{name}] predicted resonance 2 f_coupled = {float(rj.predicted_resonance_hz(body)):.6g} Hz")
        entry = {"body": rj.body_to_dict(body), "predicted_hz": float(pred)}
        if not args.no_verify:
            with c.phase(args, f"[{name}] verification sweep over {grid.size} frequencies"):
                v = rj.verification_sweep(
                    body, grid, accel_amplitude=args.accel, t1=args.verify_t1, width_level=args.width_level
                )
            spin = np.asarray(v.spin, dtype=float)
            top = f"{np.max(spin[np.isfinite(spin)]):.4g}" if np.isfinite(spin).any() else "nan (every lane failed)"
            print(
                f"[{name}] simulated spin peak (verification sweep, {v.method}, t1 = {v.t1:.3g} s, "
                f"step {v.grid_step_hz:.3g} Hz): {v.peak_hz:.6g} Hz, spin {top} rad/s, "
                + _width_text(v.width_hz, args.width_level)
                + (
                    " (at the edge of the grid: the peak may lie outside it)"
                    if v.peak_hz in (v.freqs_hz[0], v.freqs_hz[-1])
                    else ""
                )
                + ("" if v.ok.all() else f"; {int((~v.ok).sum())} lanes FAILED")
            )
            entry["verification"] = {
                "freqs_hz": v.freqs_hz.tolist(),
                "spin": [None if not np.isfinite(s) else float(s) for s in v.spin],
                "ok": v.ok.tolist(),
                "peak_hz": v.peak_hz,
                "t1": v.t1,
                "method": v.method,
                "width_hz": None if not np.isfinite(v.width_hz) else v.width_hz,
                "width_level": args.width_level,
            }
        out[name] = entry
    out["report"] = _jsonable(res.linear.report)
    out["history"] = np.asarray(res.linear.history).tolist()
    if res.nonlinear is not None:
        out["nonlinear"]["history"] = list(res.nonlinear.history)
        out["nonlinear"]["report"] = _jsonable(res.nonlinear.report)
    # The designed body (of the stage asked for) at top level, so that `--body design.json` reads it.
    out["body"] = rj.body_to_dict(res.body)
    out["start_body"] = c.body_label(args)
    c.make_parent(out_file)
    with open(out_file, "w") as f:
        json.dump(out, f, indent=1)
    print(f"wrote {out_file} (read it back with --body {out_file})")
    emit({"out": out_file, **out})
    return 0


def _tolerances(text):
    out = {}
    for item in text.split(","):
        name, eq, value = item.partition("=")
        c.require(bool(eq) and bool(name.strip()), f"--tolerances must be NAME=HALF_WIDTH,... (SI units), got {text!r}")
        out[name.strip()] = c.parse_floats(value, f"--tolerances {name.strip()}", 1)[0]
    return c.parameter_values(out, "--tolerances")


def run_power(args, emit) -> int:
    """`--objective power`: rj.design_harvester on --vibration (or the sine --accel/--freq)."""
    c.require(args.target_hz is None, "--target-hz does not apply to --objective power (it maximises the power)")
    c.require(
        math.isfinite(args.accel) and 0 < args.accel < rj.G,
        f"--accel must be in (0, g = {rj.G:g}) m/s^2 (the rolling model keeps contact), got {args.accel!r}",
    )
    c.positive(args.freq, "--freq", "Hz")
    c.positive(args.t1, "--t1", "s")
    c.positive(args.t_avg, "--t-avg", "s")
    c.require(args.t_avg <= args.t1, f"--t-avg must be <= --t1 = {args.t1:g} s, got {args.t_avg!r}")
    c.require(args.steps >= 0, f"--steps must be >= 0, got {args.steps}")
    c.require(args.starts >= 1, f"--starts must be >= 1, got {args.starts}")
    c.require(args.samples >= 1, f"--samples must be >= 1, got {args.samples}")
    lo, hi = c.parse_floats(args.load_bounds, "--load-bounds", 2, "N m s (lo,hi)")
    c.require(0 < lo < hi, f"--load-bounds must be lo,hi with 0 < lo < hi (N m s), got {args.load_bounds!r}")
    if args.load is not None:
        c.positive(args.load, "--load", "N m s")
    tolerances = _tolerances(args.tolerances) if args.tolerances else None
    segments = c.parse_floats(args.segments, "--segments", unit="s") if args.segments else None
    out_file = c.out_path("design", args, (".json",))
    base = c.vibration_from_args(args)
    source = args.vibration if base is not None else f"sine {args.accel:g} m/s^2 at {args.freq:g} Hz"
    if base is None:
        base = rj.Sinusoid(args.accel, args.freq)
    init = c.body_from_args(args)
    cons = rj.DesignConstraints(
        a1=(args.amin, args.amax),
        a2=(args.amin, args.amax),
        a3=(args.amin, args.amax),
        stability_margin=args.margin,
        density=args.density,
    )
    with c.phase(
        args,
        f"harvester design: {args.starts} starts x {args.steps} gradient steps, then an independent "
        "re-measurement (compiling on a first run)",
    ):
        res = rj.design_harvester(
            base,
            init,
            free=args.free or ("a2", "a3", "delta"),
            constraints=cons,
            load=args.load,
            load_bounds=(lo, hi),
            t1=args.t1,
            t_avg=args.t_avg,
            offset=args.offset,
            n_starts=args.starts,
            steps=args.steps,
            tolerances=tolerances,
            n_samples=args.samples,
            segments=segments,
            remeasure=None if args.remeasure_t1 is None else {"t1": args.remeasure_t1},
        )
    print(
        f"vibration: {source}; strongest lines "
        + ", ".join(f"{f:.4g} Hz ({a:.3g} m/s^2)" for f, a in zip(res.lines_hz, res.lines_accel))
    )
    print(res.summary())
    out = {
        "format": "rattlejax.design",
        "objective": "power",
        "vibration": source,
        "free": c.public_parameter_names(res.report["free"]),
        "body": rj.body_to_dict(res.body),
        "load": res.load,
        "load_fraction": res.load_fraction,
        "power": res.power,
        "objective_value": res.objective,
        "window": list(res.window),
        "offset": res.offset,
        "remeasured": _jsonable(dict(vars(res.remeasured))),
        "predicted_hz": res.predicted_hz,
        "lines_hz": res.lines_hz.tolist(),
        "lines_accel": res.lines_accel.tolist(),
        "gradient": dict(zip(c.public_parameter_names(res.gradient), res.gradient.values())),
        "stages": {
            k: {
                "body": rj.body_to_dict(s.body),
                "load": s.load,
                "power": s.power,
                "predicted_hz": s.predicted_hz,
                "origin": s.origin,
            }
            for k, s in res.stages.items()
        },
        "comparisons": {
            k: {
                "description": v.description,
                "body": rj.body_to_dict(v.body),
                "load": v.load,
                "power": v.power,
                "remeasured": _jsonable(dict(vars(v.remeasured))),
                "gain": v.gain,
                "remeasured_gain": v.remeasured_gain,
                "predicted_hz": v.predicted_hz,
            }
            for k, v in res.comparisons.items()
        },
        "robustness": _jsonable(dict(res.robustness)) if res.robustness is not None else None,
        "history": _jsonable(list(res.history)),
        "starts": _jsonable(list(res.starts)),
        "report": _jsonable(dict(res.report)),
        "start_body": c.body_label(args),
        "units": {"power": "W", "load": "N m s", "window": "s", "frequency": "Hz"},
    }
    c.make_parent(out_file)
    with open(out_file, "w") as f:
        json.dump(out, f, indent=1)
    print(
        f"wrote {out_file} (harvest with it: rattlejax harvest --body {out_file}"
        + (
            f" --vibration {args.vibration}{' --periodic' if args.periodic else ''})"
            if args.vibration
            else f" --freq {args.freq:g} --accel {args.accel:g})"
        )
    )
    emit({"out": out_file, **out})
    return 0


def _nonlinear_options(args) -> dict:
    opts = dict(accel_amplitude=args.accel, objective=args.objective)
    if args.objective == "spin":
        opts.update(spin_weight=0.2, steps=6)
    elif args.objective == "bandwidth":
        opts.update(spin_weight=0.1, steps=2, window=0.1, width_level=args.width_level)
    return opts


def _jsonable(x):
    import numpy as np

    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    return x
