"""`rattlejax sensor`: a bank of rattlebacks as a vibration-frequency sensor."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys

import rattlejax as rj

from . import _common as c

WAVEFORMS = ("sine", "square", "random")


def _waveform_choice(text: str) -> str:
    if text == "csv":  # the old spelling: --waveform csv --csv FILE
        c.deprecation("--waveform csv", "--vibration CSV alone")
        return "csv"
    if text not in WAVEFORMS:
        raise argparse.ArgumentTypeError(f"invalid choice {text!r} (choose from {', '.join(WAVEFORMS)})")
    return text


def _waveform(args) -> str:
    """sine, square, random, or csv (the --vibration record), checked against --vibration."""
    if args.waveform == "csv":
        c.require(bool(args.vibration), "--waveform csv needs --vibration CSV (or give --vibration CSV alone)")
        return "csv"
    if args.vibration:
        c.require(
            args.waveform is None,
            f"--vibration replaces --waveform (the record is the platform motion); drop --waveform {args.waveform}",
        )
        return "csv"
    return args.waveform or "sine"


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "sensor",
        help="design or load a rattleback sensor bank, shake it, estimate the platform frequency",
        description=(
            "A bank of --n-bodies rattlebacks (scaled copies of the body, resonances log-spaced over --band, or "
            "loaded from --bank JSON) shaken by one platform motion (a --waveform, or a measured --vibration "
            "record); prints each spin at --t-read and the estimated frequency."
        ),
    )
    c.add_body_options(p)
    g = p.add_argument_group("bank")
    g.add_argument(
        "--band",
        metavar="F_LO,F_HI",
        default="12,30",
        help="band of the bank's resonances f_lo,f_hi in Hz (default %(default)s)",
    )
    g.add_argument(
        "--n-bodies", dest="n_bodies", type=int, default=6, help="number of rattlebacks K (default %(default)s)"
    )
    c.deprecated_alias(g, "-K", "--K", new="--n-bodies", dest="n_bodies", type=int)
    g.add_argument(
        "--bank-method",
        dest="bank_method",
        choices=("scaled", "design"),
        default="scaled",
        help="bank design: similar copies of the body (scaled) or design_for_resonance (design) (default %(default)s)",
    )
    c.deprecated_alias(g, "--method", new="--bank-method", dest="bank_method", choices=("scaled", "design"))
    g.add_argument(
        "--bank",
        metavar="JSON",
        help="load the bank instead: a file written by `rattlejax sensor --out`, or a JSON list of bodies",
    )
    g = p.add_argument_group("platform")
    g.add_argument(
        "--waveform",
        type=_waveform_choice,
        metavar="{" + ",".join(WAVEFORMS) + "}",
        help="platform motion at --freq and --accel (default sine; --vibration gives a measured record instead)",
    )
    c.add_freq_option(g)
    c.add_accel_option(g)
    g.add_argument("--bandwidth", type=float, default=2.0, help="random: band width in Hz (default %(default)s)")
    g.add_argument("--seed", type=int, default=0, help="random: seed (default %(default)s)")
    c.add_vibration_options(g, deprecated_csv=True)
    g = p.add_argument_group("read-out")
    g.add_argument("--t-read", type=float, default=5.0, help="read-out time in s (default %(default)s)")
    g.add_argument(
        "--threshold",
        type=float,
        default=1.0,
        help="detection threshold on |spin - spin with the platform at rest| in rad/s (default %(default)s)",
    )
    c.add_tilt_option(g)
    g.add_argument(
        "--bias",
        type=float,
        default=1.0,
        help="ratio fastest-spin-up / predicted resonance (calibrate_bias; default %(default)s)",
    )
    c.add_out_option(p, "write the bank and the reading as JSON (.json; readable by --bank)", None)
    p.add_argument("--save-bank", metavar="JSON", help=argparse.SUPPRESS)  # deprecated: the bank alone, as a list
    c.add_json_option(p)
    c.add_quiet_option(p)
    p.set_defaults(func=run, datasets=True)


def _base(args):
    if args.waveform == "sine":
        return rj.Sinusoid(args.accel, args.freq)
    if args.waveform == "square":
        return rj.PeriodicWave.square(args.accel, args.freq, 7)
    if args.waveform == "random":
        return rj.RandomVibration.flat(
            args.accel,
            args.freq - args.bandwidth / 2,
            args.freq + args.bandwidth / 2,
            period=max(64.0, 2 * args.t_read),
            seed=args.seed,
        )
    return c.vibration_from_args(args)


def _load_bank(path: str):
    try:
        with open(path, encoding="utf-8") as f:
            data = json.load(f)
    except FileNotFoundError:
        raise ValueError(f"--bank {path!r} does not exist") from None
    except UnicodeDecodeError:
        raise ValueError(f"--bank {path!r} is not a JSON text file") from None
    except json.JSONDecodeError as e:
        raise ValueError(f"--bank {path!r} is not valid JSON ({e.msg} at line {e.lineno})") from None
    if isinstance(data, dict) and "bank" in data:
        data = data["bank"]
    if not isinstance(data, list) or not data:
        raise ValueError(
            f"--bank {path!r} must hold a non-empty list of bodies (or the output of `rattlejax sensor --out`)"
        )
    return [rj.body_from_dict(d, source=f"--bank {path!r}, body {k}") for k, d in enumerate(data)]


def run(args) -> int:
    import numpy as np

    c.check_body_args(args)
    c.require(args.n_bodies >= 1, f"--n-bodies (number of rattlebacks) must be >= 1, got {args.n_bodies}")
    args.waveform = _waveform(args)
    c.positive(args.t_read, "--t-read", "s")
    c.positive(args.threshold, "--threshold", "rad/s")
    c.require(math.isfinite(args.accel) and args.accel >= 0, f"--accel must be >= 0 m/s^2, got {args.accel!r}")
    if args.waveform != "csv":
        c.positive(args.freq, "--freq", "Hz")
    tilt = tuple(c.parse_tilt(args))
    band = None if args.bank else c.parse_floats(args.band, "--band", 2, "Hz (f_lo,f_hi)")
    if args.out:
        c.out_path("sensor", args, (".json",))

    base = _base(args)  # a bad --vibration file is reported before the bank is designed
    if args.bank:
        arr = rj.sensor_array_from_bodies(_load_bank(args.bank))
    else:
        with c.phase(args, f"sensor: designing a bank of {args.n_bodies} over {band[0]:g}-{band[1]:g} Hz"):
            arr = rj.design_sensor_array(
                band[0], band[1], args.n_bodies, reference=c.body_from_args(args), method=args.bank_method
            )
    with c.phase(
        args, f"sensor: shaking the {arr.size} bodies for {args.t_read:g} s, then at rest (compiling on a first run)"
    ):
        resp = rj.read_sensor_array(arr, base, t_read=args.t_read, tilt=tilt)
        spins, ok = resp["spin"].values, ~resp["failed"].values
        n0 = rj.sensor_baseline_spins(arr, t_read=args.t_read, tilt=tilt)[:, 0]
    est = rj.estimate_frequency(arr, spins[:, 0], threshold=args.threshold, bias=args.bias, baseline=n0)
    result = {
        "bank": [rj.body_to_dict(arr.body(k)) for k in range(arr.size)],
        "resonances_hz": [float(f) for f in np.asarray(arr.resonances_hz)],
        "waveform": args.waveform,
        "t_read_s": args.t_read,
        "tilt": list(tilt),
        "spin_rad_s": [c.finite_or_none(s) for s in spins[:, 0]],
        "spin_at_rest_rad_s": [c.finite_or_none(s) for s in n0],
        "ok": [bool(x) for x in np.asarray(ok).ravel()],
        "detected": bool(est.detected),
        "estimated_freq_hz": c.finite_or_none(est.freq_hz) if est.detected else None,
        "index": int(est.index) if est.detected else None,
        "units": {"frequency": "Hz", "spin": "rad/s", "time": "s"},
    }
    if args.out:
        c.make_parent(args.out)
        with open(args.out, "w") as f:
            json.dump(result, f, indent=1)
    if args.save_bank:
        c.deprecation("--save-bank", "--out (it writes the bank and the reading)")
        c.make_parent(args.save_bank)
        with open(args.save_bank, "w") as f:
            json.dump(result["bank"], f, indent=1)
    if args.json:
        print(json.dumps(result, indent=2))
        if args.out:
            c.say(args, f"wrote {args.out}")
        return 0
    print(f"bank of {arr.size}; platform: {type(base).__name__}; read-out at {args.t_read:g} s; initial tilt {tilt}")
    print(f"{'k':>3} {'resonance (Hz)':>15} {'mass (g)':>9} {'a1 (mm)':>8} {'spin (rad/s)':>13} {'at rest':>9} ok")
    for k in range(arr.size):
        b = arr.body(k)
        mark = " <" if est.detected and k == est.index else ""
        print(
            f"{k:3d} {float(arr.resonances_hz[k]):15.3f} {float(b.mass) * 1e3:9.3g} {float(b.semi_axes[0]) * 1e3:8.3g} "
            f"{spins[k, 0]:13.4g} {n0[k]:9.4g} {bool(ok[k])}{mark}"
        )
    if not np.all(ok):
        print(f"rattlejax: warning: {int((~np.asarray(ok)).sum())} failed lane(s), spin NaN", file=sys.stderr)
    if est.detected:
        print(f"estimated base frequency: {est.freq_hz:.3f} Hz")
    else:
        print(f"no rattleback's spin changed by more than {args.threshold:g} rad/s from its spin at rest: not detected")
    if args.out:
        print(f"wrote {args.out} (read the bank back with --bank {os.fspath(args.out)})")
    return 0
