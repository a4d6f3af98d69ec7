"""Checks of the model's objects (`Rattleback`, excitations, `Model`), run eagerly on
concrete values before anything is compiled.

With the generic checks of `_checks` (numbers, shapes, states, times) this is the
validation layer of the package: every public entry point calls these functions on its
arguments, and the messages follow the form of `_checks`. This module imports the model
modules; they import only `_checks`, so no import cycle remains.

docs/errors.md lists every error a user can meet, with its cause and remedy.
"""

from __future__ import annotations

import warnings

import numpy as np

from ._body import Rattleback
from ._checks import (
    as_real,
    check_below_g,
    check_finite,
    check_nonnegative,
    check_positive,
    check_trailing_shape,
    first_where,
    numeric_leaves,
    where_index,
)
from ._contact_law import check_contact, is_coulomb
from ._dissipation import AbstractDissipation
from ._dynamics import Model
from ._excitation import AbstractExcitation, Sinusoid


class UnstableUprightWarning(UserWarning):
    """The upright rest state of the given body is unstable."""


def check_body(body, *, warn_unstable: bool = True):
    r"""Validate a (possibly batched) `Rattleback`.

    **Raises:**

    - `TypeError` if `body` is not a `Rattleback` or a leaf is not real numbers.
    - `ValueError` naming the parameter: wrong shapes, non-positive mass, semi-axes or
        principal moments, moments violating the triangle inequalities
        ($I_{ii} \le I_{jj} + I_{kk}$), non-finite `delta` or `com_offset`, a centre of
        mass at or beyond the surface ($|h| \ge a_3$).

    **Warns:**

    `UnstableUprightWarning` when a radius of curvature at the upright contact point,
    $a_1^2/a_3$ or $a_2^2/a_3$, is below the centre-of-mass height $a_3 - h$.
    """
    if not isinstance(body, Rattleback):
        raise TypeError(f"body must be a rattlejax.Rattleback, got {type(body).__name__}")
    check_trailing_shape("semi_axes", body.semi_axes, (3,), "(a1, a2, a3) in m")
    check_trailing_shape("principal_inertia", body.principal_inertia, (3,), "(I11, I22, I33) in kg m^2")
    check_positive("mass", body.mass, "kg")
    check_positive("semi_axes", body.semi_axes, "m")
    check_positive("principal_inertia", body.principal_inertia, "kg m^2")
    check_finite("delta", body.delta, "rad")
    check_finite("com_offset", body.com_offset, "m")
    J = as_real("principal_inertia", body.principal_inertia)
    if J is not None:
        tol = 1e-12 * np.max(J, axis=-1)
        for i, (j, k) in enumerate(((1, 2), (0, 2), (0, 1))):
            bad = J[..., i] > J[..., j] + J[..., k] + tol
            if bad.any():
                row = J[bad][0]
                raise ValueError(
                    f"principal_inertia must satisfy the triangle inequalities (each moment at most the sum of "
                    f"the other two), got {row.tolist()!r} kg m^2 with I{i + 1}{i + 1} = {row[i]:.6g} > "
                    f"I{j + 1}{j + 1} + I{k + 1}{k + 1} = {row[j] + row[k]:.6g}{where_index(bad)} "
                    "(no rigid body has such moments)"
                )
    a = as_real("semi_axes", body.semi_axes)
    h = as_real("com_offset", body.com_offset)
    if a is not None and h is not None:
        a3 = a[..., 2]
        bad = ~(np.abs(h) < a3)
        if bad.any():
            a3b = first_where(a3, bad)
            raise ValueError(
                f"com_offset must lie inside the body, |h| < a3, got h = {first_where(h, bad)!r} m with "
                f"a3 = {a3b!r} m{where_index(bad)} (valid range: {-a3b!r} < com_offset < {a3b!r} m)"
            )
        if warn_unstable:
            height = a3 - h
            rho = np.minimum(a[..., 0] ** 2, a[..., 1] ** 2) / a3
            unstable = rho < height
            if unstable.any():
                warnings.warn(
                    "upright rest is unstable: a radius of curvature at the contact point "
                    f"(min(a1^2, a2^2)/a3 = {first_where(rho, unstable):.4g} m) is below the centre-of-mass "
                    f"height a3 - h = {first_where(height, unstable):.4g} m{where_index(unstable)}",
                    UnstableUprightWarning,
                    stacklevel=3,
                )


def check_excitation(base, *, g=None, name: str = "base", below_g: bool = True):
    """Validate a platform excitation: finite fields, frequencies > 0 Hz, peak acceleration below `g`.

    **Raises:**

    `TypeError` if `base` is not an `AbstractExcitation`; `ValueError` for a
    non-finite field, a frequency that is not > 0 Hz (a zero, negative, NaN or
    infinite forcing frequency), or (with `below_g`, the rolling model) a peak
    acceleration at or above `g`.
    """
    if not isinstance(base, AbstractExcitation):
        raise TypeError(f"{name} must be an excitation (e.g. rattlejax.Sinusoid) or None, got {type(base).__name__}")
    if isinstance(base, Sinusoid):
        check_finite(f"{name}.accel_amplitude", base.accel_amplitude, "m/s^2")
        check_positive(f"{name}.freq_hz", base.freq_hz, "Hz")
        check_finite(f"{name}.phase", base.phase, "rad")
    else:
        for leaf in numeric_leaves(base):
            check_finite(f"{name} ({type(base).__name__}) field", leaf)
        fmax = getattr(base, "max_freq_hz", None)
        if fmax is not None:
            check_positive(f"{name}.max_freq_hz", fmax, "Hz")
    peak = as_real(f"{name}.peak_accel()", base.peak_accel(), "m/s^2")
    if peak is not None:
        check_finite(f"{name}.peak_accel()", peak, "m/s^2")
    gg = None if g is None else as_real("g", g, "m/s^2")
    if below_g and peak is not None and gg is not None:
        bad = ~(peak < gg)
        if bad.any():
            check_below_g(f"{name}.peak_accel()", first_where(peak, bad), gg, where_index(bad))


def check_model(model, *, warn_unstable: bool = True):
    """Validate a `Model`: its body, g > 0, its excitation (frequency > 0, acceleration below g), its drag.

    **Raises:**

    `TypeError` for fields of the wrong kind; `ValueError` as `check_body`,
    `check_excitation`, and for a negative drag coefficient.
    """
    if not isinstance(model, Model):
        raise TypeError(f"model must be a rattlejax.Model, got {type(model).__name__}")
    check_body(model.body, warn_unstable=warn_unstable)
    check_positive("g", model.g, "m/s^2")
    check_contact(model.contact)
    if model.base is not None:
        check_excitation(model.base, g=model.g, name="model.base", below_g=not is_coulomb(model.contact))
    if model.drag is not None:
        if not isinstance(model.drag, AbstractDissipation):
            raise TypeError(
                f"drag must be a dissipation (e.g. rattlejax.paper_drag()) or None, got {type(model.drag).__name__}"
            )
        for leaf in numeric_leaves(model.drag):
            check_nonnegative("drag coefficients", leaf)
