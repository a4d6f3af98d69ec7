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
    # the intervals documented in docs/presets.md (mm, mm, rad): they depend on each
    # residual's scaling by half a unit of its last printed digit
    doc = {"a2": (10.36635e-3, 10.36696e-3), "a3": (9.96794e-3, 9.96839e-3), "delta": (0.163724, 0.163782)}
    for k, (lo, hi) in doc.items():
        tol = 1e-8 if k != "delta" else 1e-6
        assert abs(res.interval[k][0] - lo) < tol and abs(res.interval[k][1] - hi) < tol, (k, res.interval[k])
    # the reported model values, recomputed independently from the identified body
    b = res.body
    m0, m5 = rj.modes(b, 0.0), rj.modes(b, 0.5)
    w = lambda f: 2 * np.pi * float(f)
    indep = [
        w(m0.freq_coupled_hz),
        w(m0.freq_uncoupled_hz),
        float(m5.growth_coupled),
        w(m5.freq_coupled_hz),
        float(m5.growth_uncoupled),
        w(m5.freq_uncoupled_hz),
    ]
    np.testing.assert_allclose([v for _, v, _ in res.fitted], indep, rtol=1e-9, atol=1e-12)
    printed_values = [63.225, 7.24, -0.4558, 63.226, 0.006, 7.246]
    half_widths = [5e-4, 5e-3, 5e-5, 5e-4, 5e-4, 5e-4]  # half a unit of each last printed digit
    np.testing.assert_allclose(
        [r for _, _, r in res.fitted], (np.array(indep) - printed_values) / half_widths, atol=1e-6
    )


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
    # docs/presets.md: delta in [0.16640, 0.17079], h in [-3.534, -3.487] mm
    assert abs(dh.interval["delta"][0] - 0.16640) < 1e-5 and abs(dh.interval["delta"][1] - 0.17079) < 1e-5
    assert abs(lo + 3.534e-3) < 1e-6 and abs(hi + 3.487e-3) < 1e-6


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


@pytest.mark.parametrize(
    "kw, error, match",
    [
        (dict(observations=[("63.225", "coupled")]), TypeError, "Observation objects"),
        (dict(predict=[1.0]), TypeError, "Observation objects"),
        (dict(free=("delta", "delta")), ValueError, "twice"),
        (dict(free=("I11",)), ValueError, "not used by the inertia model 'solid_ellipsoid'"),
        (dict(free=("com_offset",), inertia="semi_ellipsoid"), ValueError, "not used by the inertia model"),
        (dict(observations=PAPER_II + [table("I11", "1e-3")]), ValueError, "table entry 'I11' is not a parameter"),
        (dict(observations=[eigenvalue("-10.62", "coupled")]), ValueError, "rest frequency.*must be > 0"),
        (
            dict(initial={"mass": 4.5, "a1": 0.845, "a2": 0.268, "a3": 0.259, "delta": 0.17, "radius": 1.0}),
            ValueError,
            r"unknown parameters \['radius'\]",
        ),
        (
            dict(initial={"mass": "4.5", "a1": 0.845, "a2": 0.268, "a3": 0.259, "delta": 0.17}),
            TypeError,
            r"initial\['mass'\] must be a real number in kg",
        ),
        (
            dict(initial={"mass": 4.5, "a1": 0.845, "a2": 0.268, "a3": 0.259, "delta": np.nan}),
            ValueError,
            r"initial\['delta'\] must be finite",
        ),
        (
            dict(initial={"mass": -4.5, "a1": 0.845, "a2": 0.268, "a3": 0.259, "delta": 0.17}),
            ValueError,
            "do not describe a possible body: mass must be finite and > 0",
        ),
        (
            dict(initial={"mass": 4.5, "a1": 0.845, "a2": 0.268, "a3": 0.259, "delta": 0.17, "com_offset": 0.3}),
            ValueError,
            "do not describe a possible body: com_offset must lie inside the body",
        ),
        (dict(initial=[4.5, 0.845]), TypeError, "initial must be a dict"),
        (dict(g=0.0), ValueError, "g must be finite and > 0"),
        (dict(rtol=-1.0), ValueError, "rtol must be finite and > 0"),
        (dict(max_steps=2.5), TypeError, "max_steps must be an int"),
        (dict(inertia="cube"), ValueError, "inertia must be one of"),
    ],
)
def test_identify_refuses_bad_input_before_fitting(kw, error, match):
    """Each of these once reached the fit: a KeyError inside the trace, a division by a zero
    rest frequency, a silently ignored misspelt parameter, a fit from an impossible body."""
    args = {
        "observations": PAPER_II,
        "free": ("delta",),
        "initial": {"mass": 4.5, "a1": 0.845, "a2": 0.268, "a3": 0.259, "delta": 0.17},
        **kw,
    }
    with pytest.raises(error, match=match):
        rj.identify(args.pop("observations"), args.pop("free"), args.pop("initial"), **args)


def test_identification_inputs_are_typed():
    with pytest.raises(TypeError, match="printed number must be a string"):
        rj.printed(None)
    with pytest.raises(TypeError, match="printed number"):
        rj.printed(True)
    with pytest.raises(TypeError, match="spin must be a real number"):
        eigenvalue("1.0", "coupled", "imag", "0.5")
    with pytest.raises(TypeError, match="Observation value must be a real number"):
        rj.Observation("1.0", 0.5)
    with pytest.raises(TypeError, match="Observation label must be a string"):
        rj.Observation(1.0, 0.5, label=3)
    with pytest.raises(ValueError, match=r"p lacks the parameters \['delta'\]"):
        rj.body_from_parameters({"mass": 1.0, "a1": 0.04, "a2": 0.01, "a3": 0.009})
    with pytest.raises(ValueError, match=r"lacks the parameters \['I11', 'I22', 'I33'\]"):
        rj.body_from_parameters({"mass": 1.0, "a1": 0.04, "a2": 0.01, "a3": 0.009, "delta": 0.1}, "principal")
    with pytest.raises(ValueError, match="inertia must be one of"):
        rj.body_from_parameters({"mass": 1.0, "a1": 0.04, "a2": 0.01, "a3": 0.009, "delta": 0.1}, "cube")


# --- CLI `rattlejax identify` (shares the compiled fits above: same observation shapes) ---

GENERAL_I = [
    "identify",
    "--rest",
    "63.225,7.24",
    "--spin",
    "0.5",
    "--spin-eig=-0.4558+63.226j,0.006+7.246j",
    "--free",
    "a2,a3,delta",
    "--start",
    "mass=7e-4,a1=0.047,a2=0.01,a3=0.01,delta=0.2",
]


def _cli_json(capsys, argv):
    import json

    from rattlejax.cli import main

    assert main(argv + ["--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_cli_paper_I_writes_a_body_that_modes_reads(capsys, tmp_path):
    out = tmp_path / "id.json"
    d = _cli_json(capsys, ["identify", "--paper", "I", "--out", str(out)])
    assert d["consistent"] and d["n_fitted"] == 6 and d["n_free"] == 3 and d["n_predicted"] == 0
    assert [r["id"] for r in d["fitted"]] == ["rest-c", "rest-u", "n0.5-c-re", "n0.5-c-im", "n0.5-u-re", "n0.5-u-im"]
    a = np.asarray(rj.PRESETS["paper-I"].semi_axes)
    assert abs(d["parameters"]["a2"] - a[1]) < 1e-6 and abs(d["parameters"]["a3"] - a[2]) < 1e-6
    lo, hi = d["interval"]["delta"]
    assert lo < d["parameters"]["delta"] < hi and hi - lo < 1e-3
    # the written file is a body for every other subcommand: its modes give the printed numbers
    m = _cli_json(capsys, ["modes", "--body", str(out), "--spin", "0.5"])
    assert abs(m["coupled"]["growth_rate_per_s"] + 0.4558) <= 5e-5
    assert abs(2 * np.pi * m["coupled"]["freq_hz"] - 63.226) <= 5e-4
    assert abs(2 * np.pi * m["uncoupled"]["freq_hz"] - 7.246) <= 5e-4


def test_cli_general_form_equals_paper_I_and_precision_counts(capsys):
    paper = _cli_json(capsys, ["identify", "--paper", "I"])
    gen = _cli_json(capsys, GENERAL_I)
    for k in ("a2", "a3", "delta"):
        assert abs(gen["parameters"][k] - paper["parameters"][k]) < 1e-12 * abs(paper["parameters"][k]) + 1e-15
    # one more printed digit on every number (a trailing zero counts: "7.2460") shrinks each
    # rounding tenfold, and with it every interval
    more = ["63.2249,7.2428", "--spin", "0.5", "--spin-eig=-0.45580+63.2261j,0.00596+7.2460j"]
    tight = _cli_json(capsys, GENERAL_I[:2] + more + GENERAL_I[6:])
    assert [r["half_width"] for r in tight["fitted"]] == pytest.approx([5e-5, 5e-5, 5e-6, 5e-5, 5e-6, 5e-5])
    assert tight["consistent"]
    w = lambda d, k: d["interval"][k][1] - d["interval"][k][0]
    assert all(w(tight, k) < 0.3 * w(gen, k) for k in ("a2", "a3", "delta"))
    # fitting three and predicting three: docs/presets.md's second row (7.246 is informative)
    pred = _cli_json(capsys, ["identify", "--paper", "I", "--predict", "n0.5-c-im,n0.5-u-re,n0.5-u-im"])
    assert pred["n_fitted"] == 3 and pred["n_predicted"] == 3
    r = {row["id"]: row["r"] for row in pred["predicted"]}
    assert abs(r["n0.5-c-im"]) < 1 and abs(r["n0.5-u-re"]) < 1 and r["n0.5-u-im"] < -5


def test_cli_paper_II_text(capsys):
    from rattlejax.cli import main

    assert main(["identify", "--paper", "II"]) == 0
    text = capsys.readouterr().out
    assert (
        "com_offset -0.00351075" in text
        and "consistent (every fitted number rounds to its printed value): True" in text
    )
    d = _cli_json(capsys, ["identify", "--paper", "II", "--free", "delta"])
    assert not d["consistent"] and d["fitted"][0]["r"] > 100  # table axes, h = 0: impossible


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--paper", "III"], "--paper must be I or II"),
        (["--rest", "63.225", "--spin", "0.5"], "each --spin needs one --spin-eig"),
        (["--rest", "63.225", "--spin", "0.5", "--spin-eig", "0.1+63j+1"], "not a complex number"),
        (["--rest", "63.225", "--spin", "0.5", "--spin-eig=-0.4+abcj"], "not a complex number"),
        (["--rest", "abc"], "--rest must be a finite number"),
        (["--rest", "1,2,3"], "one or two values"),
        (["--paper", "I", "--free", "radius"], "--free: unknown parameter 'radius'"),
        (["--paper", "I", "--predict", "rest-x"], "no observation 'rest-x'"),
        (["--paper", "I", "--inertia", "cube"], "--inertia must be one of"),
        (["--paper", "I", "--start", "a2"], "NAME=VALUE"),
        (["--table", "a9=1"], "unknown parameter 'a9'"),
        (["--free", "delta"], "no observations"),
        (["--paper", "II", "--g", "-1"], "--g must be > 0"),
    ],
)
def test_cli_bad_input(capsys, argv, message):
    from rattlejax.cli import main

    assert main(["identify"] + argv) == 2
    assert message in capsys.readouterr().err
