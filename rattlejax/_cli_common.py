"""Options shared by several subcommands: how to name a body."""

from __future__ import annotations

import argparse
import json

import numpy as np

from ._body import Rattleback
from ._presets import PRESETS, get_preset


def parse_floats(text, name: str, n: int | None = None, unit: str = "") -> list[float]:
    """Parse a comma-separated list of finite numbers given to option `name`.

    **Raises:**

    `ValueError` naming the option, its expected count and unit, if `text` is not `n`
    (any number when `n` is None) finite comma-separated numbers.
    """
    what = f"{n} " if n is not None else ""
    unit = f" in {unit}" if unit else ""
    try:
        vals = [float(x) for x in str(text).split(",")]
    except ValueError:
        vals = None
    if vals is None or (n is not None and len(vals) != n) or not all(np.isfinite(vals)):
        raise ValueError(f"{name} must be {what}finite comma-separated numbers{unit}, got {text!r}")
    return vals


def add_body_options(p: argparse.ArgumentParser) -> None:
    """Add --preset / --body / explicit geometry options to a subparser."""
    g = p.add_argument_group("body (a preset, a JSON file, or explicit solid-ellipsoid parameters)")
    g.add_argument("--preset", default="paper-I", help=f"named body: {', '.join(PRESETS)} (default paper-I)")
    g.add_argument("--body", metavar="JSON", help="body JSON file (as written by `rattlejax design` or `body_to_json`)")
    g.add_argument("--mass", type=float, help="mass M in kg (solid ellipsoid; overrides the preset)")
    g.add_argument("--semi-axes", metavar="A1,A2,A3", help="semi-axes in m, e.g. 0.047,0.0104,0.00997")
    g.add_argument("--delta", type=float, help="inertia-axis angle delta in rad")
    g.add_argument("--com-offset", type=float, help="centre-of-mass offset h in m (positive: lower)")


def body_to_dict(body: Rattleback) -> dict:
    """A JSON-ready description of a single body (SI units, rad)."""
    return {
        "mass": float(body.mass),
        "semi_axes": [float(x) for x in np.asarray(body.semi_axes)],
        "principal_inertia": [float(x) for x in np.asarray(body.principal_inertia)],
        "delta": float(body.delta),
        "com_offset": float(body.com_offset),
        "units": {"mass": "kg", "semi_axes": "m", "principal_inertia": "kg m^2", "delta": "rad", "com_offset": "m"},
    }


def body_from_dict(d: dict) -> Rattleback:
    """Inverse of `body_to_dict`; a top-level "body" key is accepted too."""
    d = d.get("body", d)
    missing = [k for k in ("mass", "semi_axes", "principal_inertia", "delta") if k not in d]
    if missing:
        raise ValueError(f"body JSON lacks the keys {missing}")
    return Rattleback(d["mass"], d["semi_axes"], d["principal_inertia"], d["delta"], d.get("com_offset", 0.0))


def body_from_args(args) -> Rattleback:
    """Build the body named by the options of `add_body_options`."""
    if args.body:
        with open(args.body) as f:
            body = body_from_dict(json.load(f))
    else:
        body = get_preset(args.preset)
    explicit = [args.mass, args.semi_axes, args.delta, args.com_offset]
    if any(x is not None for x in explicit):
        mass = float(body.mass) if args.mass is None else args.mass
        if args.semi_axes is not None:
            axes = parse_floats(args.semi_axes, "--semi-axes", 3, "m")
        else:
            axes = np.asarray(body.semi_axes)
        delta = float(body.delta) if args.delta is None else args.delta
        h = float(body.com_offset) if args.com_offset is None else args.com_offset
        body = Rattleback.solid_ellipsoid(mass, axes, delta, h)
    return body
