r"""Contact laws between the body and the platform, chosen per `Model` (`Model.contact`).

- `RollingContact`: the paper's model. The body rolls without slipping and never leaves the
  platform; a sweep only flags where that stops being true (`lift_off`, friction demand).
- `CoulombContact`: rolling while friction suffices, Coulomb sliding when it does not, free
  flight when the normal force would turn negative, and an impact at touchdown (Newton's
  restitution with Coulomb friction, in Brach's algebraic form). See docs/model.md,
  "Beyond rolling".

These classes hold parameters only (no dependencies on the dynamics), so that `Model` can
name them; the hybrid integration lives in `rattlejax._contact`.
"""

from __future__ import annotations

import equinox as eqx
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ._checks import as_real, to_float64, values_repr


class AbstractContact(eqx.Module):
    """A contact law between the body and the platform."""

    __repr__ = values_repr


class RollingContact(AbstractContact):
    """Rolling without slipping, always touching (the paper's model; the default).

    Results are bit-identical to a `Model` built without a contact law.
    """


class CoulombContact(AbstractContact):
    r"""Rolling, Coulomb slip, flight and impacts.

    **Fields:**

    - `mu`: Coulomb friction coefficient (dimensionless, $\ge 0$), the same for sticking and
        sliding (no separate static coefficient).
    - `restitution`: Newton's normal restitution coefficient $e \in [0, 1]$ at touchdown
        (default 0: a plastic impact).

    A body rolls while the friction it needs stays below $\mu N$; slips with friction
    $-\mu N \hat s$ opposite the slip velocity when it does not (and sticks again when the
    slip stops and friction suffices); flies freely under gravity when the normal force
    would turn negative; and at touchdown receives an impulse (Newton restitution, Coulomb
    friction, Brach's algebraic law). Equations in docs/model.md.
    """

    mu: Float[Array, ""]
    restitution: Float[Array, ""]

    def __init__(self, mu: ArrayLike, restitution: ArrayLike = 0.0):
        self.mu = to_float64("mu", mu)
        self.restitution = to_float64("restitution", restitution)


def check_contact(contact) -> None:
    """Validate a contact law: `mu` finite and >= 0, `restitution` in [0, 1].

    **Raises:** `TypeError` for an object that is not a contact law; `ValueError` naming
    the parameter, its value and the valid range.
    """
    if contact is None or isinstance(contact, RollingContact):
        return
    if not isinstance(contact, CoulombContact):
        raise TypeError(
            "contact must be rattlejax.RollingContact() or rattlejax.CoulombContact(mu, restitution), "
            f"got {type(contact).__name__}"
        )
    mu = as_real("mu", contact.mu)
    if mu is not None:
        bad = ~(np.isfinite(mu) & (mu >= 0))
        if np.any(bad):
            raise ValueError(f"mu must be finite and >= 0, got {mu[bad].ravel()[0]!r} (valid range: [0, inf))")
    e = as_real("restitution", contact.restitution)
    if e is not None:
        bad = ~(np.isfinite(e) & (e >= 0) & (e <= 1))
        if np.any(bad):
            raise ValueError(f"restitution must be in [0, 1], got {e[bad].ravel()[0]!r} (valid range: [0, 1])")


def is_coulomb(contact) -> bool:
    """Whether `contact` allows slip and flight (a `CoulombContact`)."""
    return isinstance(contact, CoulombContact)
