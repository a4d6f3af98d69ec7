"""Parameter identification from the paper's reported eigenvalues."""

import numpy as np
import pytest

import rattlejax as rj
from rattlejax._identify import eigenvalue, table

PAPER_I = [
    eigenvalue("63.225", "coupled"),
    eigenvalue("7.24", "uncoupled"),
    eigenvalue("-.4558", "coupled", "real", 0.5),
    eigenvalue("63.226", "coupled", "imag", 0.5),
    eigenvalue(".006", "uncoupled", "real", 0.5),
    eigenvalue("7.246", "uncoupled", "imag", 0.5),
]
PAPER_II = [eigenvalue("10.62", "coupled"), eigenvalue("1.203", "uncoupled")]


def test_printed():
    assert rj.printed("63.225") == (63.225, pytest.approx(5e-4))
    assert rj.printed("4.7e-2") == (0.047, pytest.approx(5e-4))
    assert rj.printed(".006") == (0.006, pytest.approx(5e-4))
    assert rj.printed("1.0e-2")[1] == pytest.approx(5e-4)
    with pytest.raises(ValueError, match="printed number"):
        rj.printed("abc")


def test_paper_I_recovers_preset_from_table_start():
    # starting guesses: the printed table (a2 = a3 = 1.0e-2 m, a degenerate start where
    # the roll frequency is zero) and a delta guess of 0.2 rad
    start = dict(mass=7e-4, a1=4.7e-2, a2=1.0e-2, a3=1.0e-2, delta=0.2)
    res = rj.identify(PAPER_I, ("a2", "a3", "delta"), start)
    assert res.converged and res.consistent and res.label_consistent and res.coupled_is_fast
    assert all(abs(r) <= 1.0 for _, _, r in res.fitted)  # all six round to the printed values
    preset = rj.PRESETS["paper-I"]
    a = np.asarray(preset.semi_axes)
    # the paper-I preset's printed digits: 10.366 mm, 9.968 mm, 0.1638 rad
    assert abs(res.parameters["a2"] - a[1]) < 1e-6
    assert abs(res.parameters["a3"] - a[2]) < 1e-6
    assert abs(res.parameters["delta"] - float(preset.delta)) < 1e-4
    for k in ("a2", "a3", "delta"):
        lo, hi = res.interval[k]
        assert lo < res.parameters[k] < hi and (hi - lo) < 1e-3 * abs(res.parameters[k])
    assert 0.9 < res.interval_check < 1.2  # linearised interval ends really sit on a rounding edge


def test_paper_II_needs_a_com_offset():
    table_body = dict(mass=4.5, a1=0.845, a2=0.268, a3=0.259, delta=0.1638)
    # table axes, delta only: impossible
    only_delta = rj.identify(PAPER_II, ("delta",), table_body)
    assert not only_delta.consistent
    # h = 0 with a2, a3 free within their table rounding: still impossible
    h0 = rj.identify(PAPER_II + [table("a2", "0.268"), table("a3", "0.259")], ("delta", "a2", "a3"), table_body)
    assert not h0.consistent
    # delta and h: exact, and it is the paper-II preset
    dh = rj.identify(PAPER_II, ("delta", "com_offset"), table_body)
    assert dh.consistent and max(abs(r) for _, _, r in dh.fitted) < 1e-6
    p = rj.PRESETS["paper-II"]
    assert abs(dh.parameters["delta"] - float(p.delta)) < 1e-5
    assert abs(dh.parameters["com_offset"] - float(p.com_offset)) < 1e-7
    lo, hi = dh.interval["com_offset"]
    assert hi < 0  # h = 0 excluded


def test_identify_bad_input():
    start = dict(mass=7e-4, a1=4.7e-2, a2=1.0e-2, a3=1.0e-2, delta=0.2)
    with pytest.raises(ValueError, match="unknown free parameter"):
        rj.identify(PAPER_II, ("radius",), start)
    with pytest.raises(ValueError, match="initial lacks"):
        rj.identify(PAPER_II, ("delta",), dict(mass=1.0))
    with pytest.raises(ValueError, match="mode"):
        eigenvalue("1.0", "pitch")
    with pytest.raises(ValueError, match="empty"):
        rj.identify([], ("delta",), start)
