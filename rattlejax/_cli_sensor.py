"""`rattlejax sensor`: a bank of rattlebacks as a vibration-frequency sensor."""

from __future__ import annotations

import json

import numpy as np

from ._cli_common import add_body_options, body_from_args, body_from_dict, parse_floats


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "sensor",
        help="design or load a rattleback sensor bank, shake it, estimate the base frequency",
        description=(
            "A bank of K rattlebacks (scaled copies of the body, resonances log-spaced over --band, or loaded from "
            "--bank JSON) shaken by one base motion; prints each spin at --t-read and the estimated frequency."
        ),
    )
    add_body_options(p)
    p.add_argument("--band", default="12,30", help="f_lo,f_hi in Hz (default 12,30)")
    p.add_argument("-K", "--K", type=int, default=6, help="number of rattlebacks (default 6)")
    p.add_argument("--bank", metavar="JSON", help="load the bank: a JSON list of bodies (as body_to_dict)")
    p.add_argument("--save-bank", metavar="JSON", help="write the bank's bodies as JSON")
    p.add_argument("--waveform", choices=("sine", "square", "random", "csv"), default="sine")
    p.add_argument("--freq", type=float, default=19.0, help="base frequency in Hz (sine/square; centre for random)")
    p.add_argument("--accel", type=float, default=3.0, help="base amplitude in m/s^2 (sine/square), RMS for random")
    p.add_argument("--bandwidth", type=float, default=2.0, help="random: band width in Hz (default 2)")
    p.add_argument("--seed", type=int, default=0, help="random: seed")
    p.add_argument("--csv", help="csv: file with time and acceleration columns")
    p.add_argument("--periodic", action="store_true", help="csv: repeat the record (else rest after its end)")
    p.add_argument("--time-column", default="time")
    p.add_argument("--accel-column", default="accel")
    p.add_argument("--t-read", type=float, default=5.0, help="read-out time in s (default 5)")
    p.add_argument("--threshold", type=float, default=1.0,
                   help="detection threshold on |spin - spin with the platform at rest| in rad/s (default 1)")
    p.add_argument("--tilt", default="0.02,0.02", help="initial tilt u1,u2 (default the paper's 0.02,0.02)")
    p.add_argument("--method", choices=("scaled", "design"), default="scaled",
                   help="bank design: similar copies of the body (scaled) or design_for_resonance (design)")
    p.add_argument("--bias", type=float, default=1.0, help="ratio fastest-spin-up / predicted resonance (calibrate_bias)")
    p.set_defaults(func=run)


def _base(args):
    from ._excitation import Sinusoid
    from ._waveforms import PeriodicWave, RandomVibration, RecordedAccel

    if args.waveform == "sine":
        return Sinusoid(args.accel, args.freq)
    if args.waveform == "square":
        return PeriodicWave.square(args.accel, args.freq, 7)
    if args.waveform == "random":
        return RandomVibration.flat(args.accel, args.freq - args.bandwidth / 2, args.freq + args.bandwidth / 2,
                                    period=max(64.0, 2 * args.t_read), seed=args.seed)
    if not args.csv:
        raise ValueError("--waveform csv needs --csv FILE")
    return RecordedAccel.from_csv(args.csv, time_column=args.time_column, accel_column=args.accel_column,
                                  periodic=args.periodic)


def run(args) -> int:
    from ._cli_common import body_to_dict
    from ._sensor import baseline_spins, design_array, estimate_frequency, from_bodies, read_array

    if args.K < 1:
        raise ValueError(f"--K (number of rattlebacks) must be >= 1, got {args.K}")
    if not args.t_read > 0:
        raise ValueError(f"--t-read must be > 0 s, got {args.t_read}")
    if not args.threshold > 0:
        raise ValueError(f"--threshold must be > 0 rad/s, got {args.threshold}")
    tilt = tuple(parse_floats(args.tilt, "--tilt", 2, "(u1,u2, about rad)"))
    if args.bank:
        with open(args.bank) as f:
            data = json.load(f)
        arr = from_bodies([body_from_dict(d) for d in data])
    else:
        lo, hi = parse_floats(args.band, "--band", 2, "Hz (f_lo,f_hi)")
        arr = design_array(lo, hi, args.K, reference=body_from_args(args), method=args.method)
    base = _base(args)
    if args.save_bank:
        with open(args.save_bank, "w") as f:
            json.dump([body_to_dict(arr.body(k)) for k in range(arr.size)], f, indent=1)
    spins, ok = read_array(arr, base, t_read=args.t_read, tilt=tilt)
    n0 = baseline_spins(arr, t_read=args.t_read, tilt=tilt)[:, 0]
    est = estimate_frequency(arr, spins[:, 0], threshold=args.threshold, bias=args.bias, baseline=n0)
    print(f"bank of {arr.size}; base: {type(base).__name__}; read-out at {args.t_read:g} s; initial tilt {tilt}")
    print(f"{'k':>3} {'resonance (Hz)':>15} {'mass (g)':>9} {'a1 (mm)':>8} {'spin (rad/s)':>13} {'at rest':>9} ok")
    for k in range(arr.size):
        b = arr.body(k)
        mark = " <" if k == est.index else ""
        print(f"{k:3d} {float(arr.resonances_hz[k]):15.3f} {float(b.mass) * 1e3:9.3g} {float(b.semi_axes[0]) * 1e3:8.3g} "
              f"{spins[k, 0]:13.4g} {n0[k]:9.4g} {bool(ok[k])}{mark}")
    if not ok.all():
        print(f"warning: {int((~ok).sum())} failed lane(s), spin NaN")
    if est.detected:
        print(f"estimated base frequency: {est.freq_hz:.3f} Hz")
    else:
        print(f"no rattleback's spin changed by more than {args.threshold:g} rad/s from its spin at rest: not detected")
    return 0
