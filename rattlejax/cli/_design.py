"""`rattlejax design`: a rattleback whose spin resonance sits at a target frequency (Hz)."""

from __future__ import annotations

import json
import math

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
    p.add_argument("--target-hz", type=float, required=True, help="target base frequency in Hz")
    p.add_argument("--free", default="a1,a2,delta",
                   help="comma-separated free parameters among a1,a2,a3,delta,h,mass (default a1,a2,delta)")
    p.add_argument("--stage", choices=("linear", "nonlinear"), default="linear",
                   help="linear: predicted resonance only; nonlinear: also place the simulated peak")
    p.add_argument("--objective", choices=("peak", "spin", "bandwidth"), default="peak",
                   help="stage two: peak only (default), or also maximise the resonant spin or the resonance "
                        "width with the peak kept at the target (spin/bandwidth imply --stage nonlinear)")
    p.add_argument("--width-level", type=float, default=0.8,
                   help="the bandwidth is the width at this fraction of the peak spin, in (0, 1) (default 0.8: "
                        "the short-horizon resonance is broad, its half-maximum region spans more than +-20%%)")
    p.add_argument("--amin", type=float, default=1e-3, help="lower bound of every free semi-axis in m (default 1e-3)")
    p.add_argument("--amax", type=float, default=0.5, help="upper bound of every free semi-axis in m (default 0.5)")
    p.add_argument("--margin", type=float, default=0.02,
                   help="stability margin: radii of curvature >= (1+margin) x centre-of-mass height (default 0.02)")
    p.add_argument("--density", type=float, help="solid of this density in kg/m^3 (mass follows the geometry)")
    p.add_argument("--starts", type=int, default=16, help="number of initial guesses, vmapped (default 16)")
    c.add_accel_option(p)
    p.add_argument("--verify-t1", type=float, help="horizon of the verification sweep in s (default 120 periods)")
    p.add_argument("--no-verify", action="store_true", help="skip the verification sweep")
    c.add_out_option(p, "output JSON (.json; readable by --body)", "out/design-<hash of the arguments>.json")
    c.add_body_options(p)
    p.set_defaults(func=run)


def run(args) -> int:
    import numpy as np

    c.check_body_args(args)
    c.positive(args.target_hz, "--target-hz", "Hz")
    c.require(math.isfinite(args.accel) and 0 < args.accel < 9.81,
              f"--accel must be in (0, 9.81) m/s^2, got {args.accel!r}")
    c.require(0 < args.width_level < 1, f"--width-level must be in (0, 1), got {args.width_level!r}")
    c.require(args.starts >= 1, f"--starts must be >= 1, got {args.starts}")
    out_file = c.out_path("design", args, (".json",))
    if args.objective != "peak" and args.stage != "nonlinear":
        print(f"--objective {args.objective} acts on the simulated peak: running --stage nonlinear")
        args.stage = "nonlinear"
    init = c.body_from_args(args)
    cons = rj.DesignConstraints(
        a1=(args.amin, args.amax), a2=(args.amin, args.amax), a3=(args.amin, args.amax),
        stability_margin=args.margin, density=args.density,
    )
    res = rj.design_for_resonance(
        args.target_hz, init, free=args.free, constraints=cons, n_starts=args.starts, stage=args.stage,
        nonlinear_options=_nonlinear_options(args),
    )
    designs = [(name, d.body, d.predicted_hz) for name, d in res.stages.items()]
    out = {"format": "rattlejax.design", "target_hz": args.target_hz, "free": list(res.free), "stage": args.stage, "objective": args.objective,
           "accel_amplitude": args.accel, "linear": {}, "units": {"frequency": "Hz", "spin": "rad/s"}}
    print(f"target {args.target_hz:.6g} Hz, free: {', '.join(res.free)}, {res.linear.report['n_converged']}"
          f"/{res.linear.report['n_starts']} starts converged")
    # The simulated peak sits below the prediction; a widened resonance needs room above it.
    grid = np.linspace(0.7, 1.3 if args.objective == "bandwidth" else 1.1, 41) * args.target_hz
    for name, body, pred in designs:
        a = np.asarray(body.semi_axes)
        print(f"[{name}] a = ({a[0]*1e3:.4f}, {a[1]*1e3:.4f}, {a[2]*1e3:.4f}) mm, delta = {float(body.delta):.5f} rad, "
              f"h = {float(body.com_offset)*1e3:.4f} mm, M = {float(body.mass)*1e3:.4g} g")
        print(f"[{name}] predicted resonance 2 f_coupled = {float(rj.predicted_resonance_hz(body)):.6g} Hz")
        entry = {"body": rj.body_to_dict(body), "predicted_hz": float(pred)}
        if not args.no_verify:
            v = rj.verification_sweep(body, grid, accel_amplitude=args.accel, t1=args.verify_t1,
                                      width_level=args.width_level)
            spin = np.asarray(v.spin, dtype=float)
            top = f"{np.max(spin[np.isfinite(spin)]):.4g}" if np.isfinite(spin).any() else "nan (every lane failed)"
            print(f"[{name}] simulated spin peak (verification sweep, {v.method}, t1 = {v.t1:.3g} s, "
                  f"step {v.grid_step_hz:.3g} Hz): {v.peak_hz:.6g} Hz, spin {top} rad/s, "
                  f"width at {args.width_level:g} x peak {v.width_hz:.4g} Hz"
                  + (" (at the edge of the grid: the peak may lie outside it)"
                     if v.peak_hz in (v.freqs_hz[0], v.freqs_hz[-1]) else "")
                  + ("" if v.ok.all() else f"; {int((~v.ok).sum())} lanes FAILED"))
            entry["verification"] = {"freqs_hz": v.freqs_hz.tolist(), "spin": [None if not np.isfinite(s) else float(s) for s in v.spin],
                                     "ok": v.ok.tolist(), "peak_hz": v.peak_hz, "t1": v.t1, "method": v.method,
                                     "width_hz": None if not np.isfinite(v.width_hz) else v.width_hz,
                                     "width_level": args.width_level}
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
