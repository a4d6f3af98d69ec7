"""`rattlejax modes`: eigenvalues, the coupled/uncoupled modes and the predicted resonance."""

from __future__ import annotations

import json
import math

import numpy as np

from ._cli_common import add_body_options, body_from_args, body_to_dict


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "modes",
        help="linear modes about upright rest / steady spin, predicted spin resonance (Hz)",
        description="Eigen-analysis of the linearised rattleback about upright steady spin (paper section 4). "
        "Frequencies in Hz, growth rates in 1/s, spin in rad/s.",
    )
    add_body_options(p)
    p.add_argument("--spin", type=float, default=0.0, help="spin rate n of the linearisation state in rad/s (default 0)")
    p.add_argument("--g", type=float, default=9.81, help="gravity in m/s^2 (default 9.81)")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.set_defaults(func=run)


def _c(z):
    return [float(np.real(z)), float(np.imag(z))]


def run(args) -> int:
    from ._linear import mode_frequencies, modes
    from ._validate import check_body

    if not math.isfinite(args.spin):
        raise ValueError(f"--spin must be finite (rad/s), got {args.spin!r}")
    if not (math.isfinite(args.g) and args.g > 0):
        raise ValueError(f"--g must be > 0 m/s^2, got {args.g!r}")
    body = body_from_args(args)
    check_body(body)
    m = modes(body, args.spin, g=args.g)
    fc, fu = (float(f) for f in mode_frequencies(body, args.g))
    out = {
        "body": body_to_dict(body),
        "spin_rad_s": float(args.spin),
        "eigenvalues": [_c(z) for z in np.asarray(m.eigenvalues)],
        "eigenvalue_order": ["coupled", "coupled*", "uncoupled", "uncoupled*", "other", "other"],
        "coupled": {
            "freq_hz": float(m.freq_coupled_hz),
            "growth_rate_per_s": float(m.growth_coupled),
            "spin_sensitivity": float(m.sensitivity_coupled),
        },
        "uncoupled": {
            "freq_hz": float(m.freq_uncoupled_hz),
            "growth_rate_per_s": float(m.growth_uncoupled),
            "spin_sensitivity": float(m.sensitivity_uncoupled),
        },
        "coupled_is_fast": bool(m.coupled_is_fast),
        "rest_closed_form_hz": {"coupled": fc, "uncoupled": fu},
        "predicted_resonance_hz": 2.0 * fc,
    }
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"linearised about upright spin n = {args.spin:g} rad/s (g = {args.g:g} m/s^2)")
    print("eigenvalues (1/s):")
    for name, z in zip(out["eigenvalue_order"], np.asarray(m.eigenvalues)):
        print(f"  {name:11s} {z.real:+.6g} {z.imag:+.6g}j")
    for key in ("coupled", "uncoupled"):
        d = out[key]
        print(f"{key:9s} mode: {d['freq_hz']:.5g} Hz, growth rate {d['growth_rate_per_s']:+.4g} 1/s, "
              f"dRe(lambda)/dn = {d['spin_sensitivity']:+.4g}")
    print(f"coupled mode is the {'faster' if out['coupled_is_fast'] else 'slower'} one")
    print(f"predicted spin resonance 2 f_coupled = {out['predicted_resonance_hz']:.4g} Hz (closed form at rest)")
    return 0
