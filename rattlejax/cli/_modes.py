"""`rattlejax modes`: eigenvalues, the coupled/uncoupled modes and the predicted resonance."""

from __future__ import annotations

import json
import math

import rattlejax as rj

from .._batch.cache import DiskCached
from . import _common as c


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "modes",
        help="linear modes about upright rest / steady spin, predicted spin resonance (Hz)",
        description="Eigen-analysis of the linearised rattleback about upright steady spin (paper section 4). "
        "Frequencies in Hz, growth rates in 1/s, spin in rad/s.",
    )
    c.add_body_options(p)
    p.add_argument(
        "--spin",
        type=float,
        metavar="N",
        default=0.0,
        help="spin rate n of the linearisation state in rad/s (default %(default)s)",
    )
    p.add_argument("--g", type=float, default=rj.G, help="gravity in m/s^2 (default %(default)s)")
    c.add_json_option(p)
    c.add_out_option(p, "also write the result as JSON to this file (.json)", None)
    p.set_defaults(func=run)


def _c(z):
    return [float(z.real), float(z.imag)]


def _jacobians_and_frequencies(body, spin, g):
    """What `modes` and `mode_frequencies` need before the eigenproblem: the Jacobian and
    its spin derivative at upright steady spin, and the rest-mode frequencies."""
    import jax.numpy as jnp

    from .. import _linear

    y = _linear.upright_spin_state(spin)
    J, Jn = _linear.mode_jacobians(rj.Model(body, g=g), y, jnp.float64(0.0))
    return J, Jn, y, rj.mode_frequencies(body, g)


_program = DiskCached(_jacobians_and_frequencies, "modes-cli", "modes")


def _analysis(body, spin, g):
    """`rj.modes(body, spin, g=g)` and `rj.mode_frequencies(body, g)` in two programs: the
    Jacobians and frequencies, kept in the CLI's compile cache (`rattlejax.cli.cache_dir`),
    then the eigenproblem, whose LAPACK calls cannot be kept there (it is small to trace)."""
    import jax
    import jax.numpy as jnp

    from .. import _linear

    J, Jn, y, freqs = _program(body, jnp.asarray(float(spin)), jnp.asarray(float(g)))
    return jax.jit(_linear.modes_of_jacobians)(J, Jn, y), freqs


def run(args) -> int:
    import numpy as np

    c.require(math.isfinite(args.spin), f"--spin must be finite (rad/s), got {args.spin!r}")
    c.positive(args.g, "--g", "m/s^2")
    c.check_body_args(args)
    if args.out:
        c.out_path("modes", args, (".json",))
    body = c.body_from_args(args)
    rj.check_body(body, warn_unstable=False)  # an unstable rest is reported below, from its eigenvalues
    m, (fc, fu) = _analysis(body, args.spin, args.g)
    fc, fu = float(fc), float(fu)
    eig = np.asarray(m.eigenvalues, dtype=np.complex128)
    # A real eigenvalue with a positive real part: the upright state diverges without oscillating.
    scale = max(float(np.max(np.abs(eig))), 1e-300)
    real = eig[np.abs(eig.imag) <= 1e-9 * scale]
    divergence = float(real.real.max()) if real.size else -math.inf
    unstable = divergence > 1e-9 * scale
    out = {
        "body": rj.body_to_dict(body),
        "body_label": c.body_label(args),
        "spin_rad_s": float(args.spin),
        "g_m_s2": float(args.g),
        "eigenvalues": [_c(z) for z in eig],
        "eigenvalue_order": ["coupled", "coupled*", "uncoupled", "uncoupled*", "other", "other"],
        "unstable": bool(unstable),
        "divergence_rate_per_s": float(divergence) if unstable else None,
        "coupled": {
            "freq_hz": c.finite_or_none(m.freq_coupled_hz),
            "growth_rate_per_s": float(m.growth_coupled),
            "spin_sensitivity": float(m.sensitivity_coupled),
        },
        "uncoupled": {
            "freq_hz": c.finite_or_none(m.freq_uncoupled_hz),
            "growth_rate_per_s": float(m.growth_uncoupled),
            "spin_sensitivity": float(m.sensitivity_uncoupled),
        },
        "coupled_is_fast": bool(m.coupled_is_fast),
        "rest_closed_form_hz": {"coupled": c.finite_or_none(fc), "uncoupled": c.finite_or_none(fu)},
        "predicted_resonance_hz": c.finite_or_none(2.0 * fc),
    }
    if args.out:
        c.make_parent(args.out)
        with open(args.out, "w") as f:
            json.dump(out, f, indent=2)
        c.say(args, f"wrote {args.out}")
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    state = "rest" if args.spin == 0 else f"spin n = {args.spin:g} rad/s"
    print(f"{out['body_label']} linearised about upright {state} (g = {args.g:g} m/s^2)")
    print("eigenvalues (1/s):")
    for name, z in zip(out["eigenvalue_order"], eig):
        print(f"  {name:11s} {z.real:+.6g} {z.imag:+.6g}j")
    if unstable:
        print(
            f"UNSTABLE: the upright {state} is unstable: a real eigenvalue {divergence:+.4g} 1/s grows "
            f"without oscillating (the body falls over; e.g. the centre of mass sits too high)"
        )
    for key in ("coupled", "uncoupled"):
        d = out[key]
        if d["freq_hz"] is None:
            print(f"{key:9s} mode: not oscillatory (real eigenvalues), rate {d['growth_rate_per_s']:+.4g} 1/s")
        else:
            print(
                f"{key:9s} mode: {d['freq_hz']:.5g} Hz, growth rate {d['growth_rate_per_s']:+.4g} 1/s, "
                f"dRe(lambda)/dn = {d['spin_sensitivity']:+.4g}"
            )
    if not unstable:
        print(f"coupled mode is the {'faster' if out['coupled_is_fast'] else 'slower'} one")
    if out["predicted_resonance_hz"] is not None:
        print(f"predicted spin resonance 2 f_coupled = {out['predicted_resonance_hz']:.4g} Hz (closed form at rest)")
    return 0
