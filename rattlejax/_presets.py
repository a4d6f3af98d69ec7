"""Named bodies from the paper, with every assumption stated."""

from __future__ import annotations

from ._body import Rattleback

#: Paper delta. The paper prints no delta; 0.1638 rad reproduces its Rattleback-I
#: eigenvalues together with the semi-axes of `paper-I` (see docs/presets.md).
PAPER_DELTA = 0.1638

PRESETS: dict[str, Rattleback] = {
    # Reconstruction of the paper's Rattleback-I: a homogeneous solid ellipsoid whose
    # a2, a3 round to the table's 1.0e-2 m and which reproduces every eigenvalue the
    # paper reports (section 4.3: +-j63.225, +-j7.24 at rest; -0.4558 +- j63.226 and
    # 0.006 +- j7.246 at w3 = +0.5).
    "paper-I": Rattleback.solid_ellipsoid(7e-4, (47.0e-3, 10.366e-3, 9.968e-3), PAPER_DELTA),
    # The table's values literally. With a2 = a3 the roll radius of curvature a2^2/a3
    # equals the centre-of-mass height a3: no roll stiffness, marginally stable upright.
    "paper-I-table": Rattleback.solid_ellipsoid(7e-4, (4.7e-2, 1.0e-2, 1.0e-2), PAPER_DELTA),
    # Rattleback-II: the table's M, a1, a2, a3 exactly, solid-ellipsoid inertia, with
    # delta and the centre-of-mass offset h identified from the paper's eigenvalues
    # +-j10.62, +-j1.203 (rattlejax.identify, docs/presets.md). No h = 0 solid ellipsoid
    # within the table's rounding reproduces both; with the table rounding taken into
    # account h lies in [-5.5, -1.6] mm (centre of mass above the geometric centre).
    "paper-II": Rattleback.solid_ellipsoid(4.5, (0.845, 0.268, 0.259), 0.16859, -3.5108e-3),
}


def get_preset(name: str) -> Rattleback:
    """Return the preset `name`; raise `ValueError` listing the valid names otherwise (`TypeError` for a non-string)."""
    if not isinstance(name, str):
        raise TypeError(f"preset name must be a string, one of {', '.join(sorted(PRESETS))}; got {name!r}")
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown preset {name!r}; valid presets: {', '.join(sorted(PRESETS))}") from None
