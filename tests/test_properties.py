"""Property-based tests of the input checks (hypothesis).

For random bodies, states, times, excitations, spectra and files, every call either
returns finite, physically consistent output or raises the documented error
(`ValueError` or `TypeError`, see docs/errors.md), never anything else.

The examples are drawn with a fixed seed (`derandomize`), so CI sees the same cases on
every run; set `RATTLEJAX_HYPOTHESIS=explore` for a longer, randomly seeded search.
Only eager functions are exercised (the validators, the closed-form linear analysis on
concrete bodies, the constructors, the file readers), so nothing compiles per example.
"""

import json
import os
import tempfile
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st

import rattlejax as rj
from rattlejax import _checks as C
from rattlejax import _validate as V
from rattlejax._identify import Observation, body_from_parameters, printed

_COMMON = dict(deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
settings.register_profile("ci", derandomize=True, **_COMMON)
settings.register_profile("explore", max_examples=500, **_COMMON)
settings.load_profile(os.environ.get("RATTLEJAX_HYPOTHESIS", "ci"))

DOCUMENTED = (ValueError, TypeError)


def _floats(*args, **kw):
    """Floats without subnormals (XLA on CPU flushes them to zero, numpy does not)."""
    return st.floats(*args, allow_subnormal=False, **kw)


P1 = rj.PRESETS["paper-I"]
G = 9.81


def few(n):
    """`n` examples in CI, the profile's own number when exploring."""
    return settings(max_examples=n) if os.environ.get("RATTLEJAX_HYPOTHESIS", "ci") == "ci" else settings()


# ----------------------------------------------------------------------------- strategies

special = st.sampled_from([0.0, -0.0, -1.0, -1e-3, np.nan, np.inf, -np.inf])
junk = st.one_of(
    st.none(),
    st.booleans(),
    st.text(max_size=4),
    st.complex_numbers(max_magnitude=10, allow_nan=False, allow_infinity=False).filter(lambda z: z.imag != 0),
    st.dictionaries(st.text(max_size=2), st.integers(), max_size=2),
)


def mostly(good, *bad):
    """`good` about four times in five, otherwise one of `bad` (a broken value); shrinks towards `good`."""
    return st.integers(0, 4).flatmap(lambda i: good if i < 4 else st.one_of(*bad))


def number(lo=-1e3, hi=1e3):
    return st.one_of(_floats(lo, hi, allow_nan=False), special)


def vector(n_max=5, elements=None):
    return st.lists(elements if elements is not None else number(), min_size=0, max_size=n_max)


@st.composite
def body_args(draw):
    """(mass, semi_axes, principal_inertia, delta, com_offset): mostly plausible, often broken somewhere."""
    a1 = draw(_floats(0.005, 0.5))
    a2 = a1 * draw(_floats(0.1, 1.0))
    a3 = a2 * draw(_floats(0.2, 1.5))
    mass = draw(_floats(1e-4, 10.0))
    sq = np.array([a1, a2, a3]) ** 2
    moments = mass / 5 * np.array([sq[1] + sq[2], sq[0] + sq[2], sq[0] + sq[1]])
    moments = moments * np.array(draw(st.lists(_floats(0.3, 3.0), min_size=3, max_size=3)))  # may break the triangle
    h = a3 * draw(_floats(-1.3, 1.3))  # may leave the body
    args = [mass, [a1, a2, a3], moments.tolist(), draw(_floats(-1.6, 1.6)), h]
    broken = draw(st.sampled_from(["none", "one", "junk"]))
    if broken != "none":
        i = draw(st.integers(0, 4))
        if broken == "junk":
            args[i] = draw(junk)
        elif i in (1, 2):
            args[i] = draw(st.one_of(vector(5), number()))
        else:
            args[i] = draw(st.one_of(number(), vector(3)))
    return args


@st.composite
def unit_states(draw):
    w = draw(st.lists(_floats(-100, 100), min_size=3, max_size=3))
    u = np.array(draw(st.lists(_floats(-1, 1), min_size=3, max_size=3)))
    assume(np.linalg.norm(u) > 1e-3)
    return np.concatenate([w, u / np.linalg.norm(u)])


states = st.one_of(
    unit_states(),
    unit_states().map(lambda y: y * 1.01),  # |u| != 1
    st.lists(number(), min_size=0, max_size=8),
    st.lists(st.lists(number(), min_size=6, max_size=6), min_size=1, max_size=2),  # a batch, shape (k, 6)
    junk,
)


# ----------------------------------------------------------------------------- bodies and the linear analysis


def _admissible(body):
    m = np.asarray(body.mass)
    a = np.asarray(body.semi_axes)
    J = np.asarray(body.principal_inertia)
    h = float(body.com_offset)
    assert m.shape == () and a.shape == (3,) and J.shape == (3,)
    assert m > 0 and np.all(a > 0) and np.all(J > 0) and abs(h) < a[2]
    for i, j, k in ((0, 1, 2), (1, 0, 2), (2, 0, 1)):
        assert J[i] <= (J[j] + J[k]) * (1 + 1e-9)


def _same_multiset(got, ref, tol):
    d = np.abs(np.asarray(got)[:, None] - np.asarray(ref)[None, :])
    from scipy.optimize import linear_sum_assignment

    rows, cols = linear_sum_assignment(d)
    assert np.max(d[rows, cols]) <= tol, (got, ref)


@few(40)
@given(body_args())
def test_random_bodies(args):
    """A body is refused with ValueError/TypeError by construction or by every linear-analysis function,
    or it is admissible and its rest eigenvalues are finite, agree with numpy's and classify its stability."""
    try:
        body = rj.Rattleback(*args)
    except DOCUMENTED as e:
        event(f"refused: {type(e).__name__}")
        return
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", rj.UnstableUprightWarning)
            rj.check_body(body)
    except DOCUMENTED as e:
        kind = type(e)
        for f in (
            rj.rest_eigenvalues,
            rj.jacobian_analytic,
            rj.mode_frequencies,
            rj.predicted_resonance_hz,
            lambda b: rj.modes(b, 0.5),
            lambda b: rj.jacobian(rj.Model(b), rj.upright_spin_state(0.0)),
        ):
            with pytest.raises(kind):
                f(body)
        return
    batch = np.broadcast_shapes(
        *(np.shape(x) for x in (body.mass, body.delta, body.com_offset)),
        body.semi_axes.shape[:-1],
        body.principal_inertia.shape[:-1],
    )
    if batch != ():  # a list where a scalar belongs: a batch of bodies sharing the other fields
        for f in (rj.rest_eigenvalues, rj.jacobian_analytic, rj.mode_frequencies, lambda b: rj.modes(b, 0.5)):
            with pytest.raises(ValueError, match="single body"):
                f(body)
        lam = np.asarray(jax.vmap(rj.rest_eigenvalues)(body))  # one sample in, one out: vmap for a batch
        assert lam.shape == batch + (6,) and np.all(np.isfinite(lam))
        return
    _admissible(body)
    lam = np.asarray(rj.rest_eigenvalues(body))
    assert lam.shape == (6,) and np.all(np.isfinite(lam))
    J = np.asarray(rj.jacobian_analytic(body))
    assert np.all(np.isfinite(J))
    _same_multiset(lam, np.linalg.eigvals(J), 1e-7 * np.max(np.abs(lam)) + 1e-12)
    height = float(body.com_height)
    rho = float(np.min(np.asarray(body.radii_of_curvature)))
    if rho > height * (1 + 1e-6):  # stable upright: two oscillations, purely imaginary roots
        assert np.max(np.abs(lam.real)) <= 1e-6 * np.max(np.abs(lam))  # sqrt of a rounded, near-zero discriminant
        fc, fu = (float(x) for x in rj.mode_frequencies(body))
        assert fc > 0 and fu > 0
        _same_multiset([fc, fu], np.abs(lam[[1, 3]].imag) / (2 * np.pi), 1e-9 * max(fc, fu))
        assert float(rj.predicted_resonance_hz(body)) == pytest.approx(2 * fc, rel=1e-12)
        # one definition of the coupled mode: the autodiff eigen-analysis names the same one
        m = rj.modes(body, 0.0)
        assert float(m.freq_coupled_hz) == pytest.approx(fc, rel=1e-6)
    elif rho < height * (1 - 1e-6):  # unstable upright: a growing root, and no resonance
        assert np.max(lam.real) > 0
        assert np.isnan(float(rj.predicted_resonance_hz(body)))
        assert np.isnan(float(rj.modes(body, 0.0).freq_coupled_hz))


@few(40)
@given(
    mass=mostly(_floats(1e-4, 10), number(), junk),
    axes=mostly(st.lists(_floats(1e-3, 1.0), min_size=3, max_size=3), vector(5), number(), junk),
    delta=mostly(_floats(-2, 2), special, junk),
)
def test_solid_ellipsoid(mass, axes, delta):
    try:
        body = rj.Rattleback.solid_ellipsoid(mass, axes, delta)
    except DOCUMENTED as e:
        event(f"refused: {type(e).__name__}")
        return
    assert body.semi_axes.shape == (3,) and body.principal_inertia.shape == (3,)
    a2 = np.asarray(body.semi_axes) ** 2
    expect = float(body.mass) / 5 * np.array([a2[1] + a2[2], a2[0] + a2[2], a2[0] + a2[1]])
    np.testing.assert_allclose(np.asarray(body.principal_inertia), expect, rtol=1e-12)


@few(60)
@given(y=states)
def test_random_states(y):
    try:
        C.check_state(y)
    except DOCUMENTED as e:
        event(f"refused: {type(e).__name__}")
        if y is not None:  # state=None is modes' default (upright spin), not a state
            with pytest.raises(DOCUMENTED):
                rj.modes(P1, state=y)
        return
    y = np.asarray(y, dtype=np.float64)
    assert y.shape == (6,) and np.all(np.isfinite(y))
    assert abs(np.linalg.norm(y[3:]) - 1) <= 1e-6


_jac = jax.jit(lambda y: rj.jacobian(rj.Model(P1), y))


@few(15)
@given(y=unit_states())
def test_jacobian_of_accepted_states_is_finite(y):
    C.check_state(y)
    J = np.asarray(_jac(jnp.asarray(y)))
    assert J.shape == (6, 6) and np.all(np.isfinite(J))


@few(60)
@given(
    t0=mostly(_floats(-10, 10), special, junk),
    span=mostly(_floats(1e-3, 10), number(-10, 10), junk),
    frac=mostly(st.lists(_floats(0, 1), min_size=1, max_size=6).map(sorted), vector(6), junk),
)
def test_random_times(t0, span, frac):
    try:
        t1 = t0 + span
    except TypeError:
        t1 = span
    try:
        ts = [t0 + f * span for f in frac]
    except TypeError:
        ts = frac
    try:
        C.check_times(t0, t1)
    except DOCUMENTED as e:
        event(f"refused: {type(e).__name__}")
        return
    a, b = float(t0), float(t1)
    assert np.isfinite(a) and np.isfinite(b) and b > a
    try:
        C.check_save_times(ts, t0, t1)
    except DOCUMENTED as e:
        event(f"refused: {type(e).__name__}")
        return
    s = np.asarray(ts, dtype=np.float64)
    assert s.ndim == 1 and s.size >= 1 and np.all(np.isfinite(s))
    assert np.all(np.diff(s) >= 0) and s[0] >= a and s[-1] <= b


# ----------------------------------------------------------------------------- excitations


def _tones(base):
    """(amplitudes, frequencies, phases) of a tone-sum excitation, as numpy arrays."""
    if isinstance(base, rj.Sinusoid):
        return (np.atleast_1d(np.asarray(x)) for x in (base.accel_amplitude, base.freq_hz, base.phase))
    if isinstance(base, rj.MultiTone):
        return np.asarray(base.accel_amplitudes), np.asarray(base.freq_hz), np.asarray(base.phases)
    if isinstance(base, rj.PeriodicWave):
        k = np.arange(1, base.harmonic_amplitudes.shape[0] + 1)
        return np.asarray(base.harmonic_amplitudes), k * float(base.fundamental_hz), np.asarray(base.harmonic_phases)
    return np.asarray(base.tone_amplitudes), np.asarray(base.tone_freqs_hz), np.asarray(base.tone_phases)


def _bounded_by_peak(base, period=1.0):
    """peak_accel() bounds the signal on a fine grid over a period (numpy: no compile per tone count)."""
    A, f, phi = _tones(base)
    t = np.linspace(0.0, period, 2049)
    a = np.cos(2 * np.pi * f[None, :] * t[:, None] + phi[None, :]) @ A
    t_check = 0.3 * period  # the numpy sum is the excitation's own signal
    expect = float(np.cos(2 * np.pi * f * t_check + phi) @ A)
    assert float(base.accel(t_check)) == pytest.approx(expect, rel=1e-9, abs=1e-9 * np.sum(np.abs(A)) + 1e-300)
    peak = float(base.peak_accel())
    assert np.all(np.isfinite(a)) and np.isfinite(peak)
    assert np.max(np.abs(a)) <= peak * (1 + 1e-9) + 1e-12


@few(60)
@given(
    A=mostly(_floats(-12, 12), special, junk),
    f=mostly(_floats(1e-2, 1e3), special, junk),
    phase=mostly(_floats(-10, 10), special, junk),
)
def test_random_sinusoids(A, f, phase):
    try:
        base = rj.Sinusoid(A, f, phase)
        V.check_model(rj.Model(P1, base))
    except DOCUMENTED as e:
        event(f"refused: {type(e).__name__}")
        return
    assert 0 < float(base.freq_hz) < np.inf and abs(float(base.accel_amplitude)) < G
    assert np.isfinite(float(base.phase))
    _bounded_by_peak(base, 1.0 / float(base.freq_hz))


@few(40)
@given(n=st.integers(1, 4), data=st.data())
def test_random_multitone(n, data):
    amps = data.draw(mostly(st.lists(_floats(-2, 2), min_size=n, max_size=n), vector(4, number(-5, 5)), junk))
    freqs = data.draw(mostly(st.lists(_floats(0.1, 100), min_size=n, max_size=n), vector(4), junk))
    phases = data.draw(mostly(_floats(-4, 4), st.lists(_floats(-4, 4), min_size=n, max_size=n), vector(4), junk))
    try:
        base = rj.MultiTone(amps, freqs, phases)
        V.check_excitation(base, g=G)
    except DOCUMENTED as e:
        event(f"refused: {type(e).__name__}")
        return
    assert np.all(np.asarray(base.freq_hz) > 0) and float(base.peak_accel()) < G
    _bounded_by_peak(base, 1.0)


@few(30)
@given(
    f0=mostly(_floats(0.1, 50), number(-5, 50), vector(2), junk),
    amps=mostly(st.lists(_floats(-3, 3), min_size=1, max_size=5), vector(5, number(-3, 3)), junk),
    phases=mostly(_floats(-4, 4), vector(5), junk),
)
def test_random_periodic_wave(f0, amps, phases):
    try:
        base = rj.PeriodicWave(f0, amps, phases)
    except DOCUMENTED as e:
        event(f"refused: {type(e).__name__}")
        return
    assert float(base.fundamental_hz) > 0
    peak = float(base.peak_accel())
    assert peak <= float(np.sum(np.abs(np.asarray(base.harmonic_amplitudes)))) * (1 + 1e-12) + 1e-300
    _bounded_by_peak(base, 1.0 / float(base.fundamental_hz))


@few(30)
@given(
    fp=mostly(st.lists(_floats(0.5, 40), min_size=2, max_size=2, unique=True).map(sorted), vector(4), junk),
    psd=mostly(st.lists(_floats(0, 5), min_size=2, max_size=2), vector(4, number(-1, 5)), junk),
    rms=mostly(st.one_of(st.none(), _floats(0.01, 5)), number(-1, 5), junk),
    period=mostly(_floats(0.5, 8.0), special, junk),
    seed=mostly(st.integers(0, 5), junk),
)
def test_random_vibration(fp, psd, rms, period, seed):
    try:
        base = rj.RandomVibration(fp, psd, rms=rms, period=period, seed=seed)
    except DOCUMENTED as e:
        event(f"refused: {type(e).__name__}")
        return
    assert np.all(np.asarray(base.tone_freqs_hz) > 0) and np.all(np.asarray(base.tone_amplitudes) >= 0)
    if rms is not None:
        assert float(base.rms) == pytest.approx(float(rms), rel=1e-9)
    _bounded_by_peak(base, float(base.period))


# ----------------------------------------------------------------------------- files


def _tmp_file(data: bytes, suffix: str) -> str:
    fd, path = tempfile.mkstemp(suffix=suffix)
    with os.fdopen(fd, "wb") as f:
        f.write(data)
    return path


_cell = st.one_of(
    _floats(-1e3, 1e3, allow_nan=False).map(repr),
    st.sampled_from(["", "nan", "inf", "-inf", "abc", " 1 ", "1e400", "#x", "0x10"]),
)
_csv_text = st.builds(
    lambda header, rows, sep: "\n".join([sep.join(header)] + [sep.join(r) for r in rows]),
    st.lists(st.sampled_from(["time", "accel", "Time [s]", "t", "a", "accel (m/s^2)", ""]), min_size=0, max_size=3),
    st.lists(st.lists(_cell, min_size=0, max_size=3), min_size=0, max_size=8),
    st.sampled_from([",", ";", "\t"]),
)


@st.composite
def _record_csv(draw):
    """A well-formed record, sometimes with one cell, the header or the encoding broken."""
    n = draw(st.integers(2, 12))
    dts = draw(st.lists(_floats(1e-3, 0.1), min_size=n, max_size=n))
    t = np.cumsum(dts)
    a = draw(st.lists(_floats(-5, 5), min_size=n, max_size=n))
    lines = [draw(mostly(st.just("time,accel"), st.sampled_from(["t,a", "time", "accel,time", "time;accel"])))]
    lines += [f"{float(ti)!r},{float(ai)!r}" for ti, ai in zip(t, a)]
    if draw(st.booleans()):
        i = draw(st.integers(0, len(lines) - 1))
        lines[i] = draw(st.sampled_from(["", "# comment", "1,2,3", "x,y", "nan,1", "1,inf", lines[0]]))
    text = "\n".join(lines)
    return draw(
        mostly(st.just(text.encode("utf-8")), st.just(text.encode("utf-16")), st.just(b"\xff\xfe" + text.encode()))
    )


@few(60)
@given(data=st.one_of(_record_csv(), st.binary(max_size=200), _csv_text.map(lambda s: s.encode("utf-8"))))
def test_random_csv_files(data):
    """Random bytes or random CSV-like text: a clean record or a ValueError naming the file."""
    path = _tmp_file(data, ".csv")
    try:
        try:
            t, a = rj.read_accel_csv(path)
        except ValueError as e:
            assert path in str(e)
            event("refused: ValueError")
            return
        assert t.ndim == 1 and t.shape == a.shape and t.size >= 1
        assert np.all(np.isfinite(t)) and np.all(np.isfinite(a)) and np.all(np.diff(t) > 0)
        try:
            rec = rj.RecordedAccel.from_csv(path)
        except ValueError:
            return
        knots = np.asarray(rec.knots)
        assert knots[0] == 0.0 and np.all(np.diff(knots) > 0)
        vals = np.asarray(rec.coeffs)[3]  # the spline's values at the knots (constant terms)
        assert (
            np.isfinite(float(rec.peak_accel()))
            and np.max(np.abs(vals)) <= float(rec.peak_accel()) * (1 + 1e-9) + 1e-12
        )
    finally:
        os.unlink(path)


_json_values = st.recursive(
    st.one_of(
        st.none(), st.booleans(), _floats(allow_nan=False, allow_infinity=False), st.integers(), st.text(max_size=5)
    ),
    lambda children: st.one_of(
        st.lists(children, max_size=3), st.dictionaries(st.text(max_size=8), children, max_size=3)
    ),
    max_leaves=8,
)
_body_json = st.fixed_dictionaries(
    {
        "mass": mostly(_floats(-1, 1), junk),
        "semi_axes": mostly(
            st.lists(_floats(-1, 1), min_size=3, max_size=3), st.lists(_floats(-1, 1), max_size=4), junk
        ),
        "principal_inertia": mostly(
            st.lists(_floats(0, 1), min_size=3, max_size=3), st.lists(_floats(0, 1), max_size=4), junk
        ),
        "delta": mostly(_floats(-1, 1), junk),
    },
    optional={"com_offset": mostly(_floats(-1, 1), junk), "units": st.just({"mass": "kg"}), "extra": junk},
)


@few(40)
@given(
    data=st.one_of(
        _body_json.map(lambda v: json.dumps(v, default=str).encode()),
        st.binary(max_size=120),
        _json_values.map(lambda v: json.dumps(v).encode()),
    )
)
def test_random_body_files(data):
    """Random bytes or JSON given as a body file: a Rattleback or a ValueError/TypeError."""
    bodyio = pytest.importorskip("rattlejax._bodyio")
    path = _tmp_file(data, ".json")
    try:
        try:
            body = bodyio.load_body(path)
        except DOCUMENTED as e:
            event(f"refused: {type(e).__name__}")
            return
        assert isinstance(body, rj.Rattleback) and body.semi_axes.shape == (3,)
    finally:
        os.unlink(path)


# ----------------------------------------------------------------------------- spectra and identification inputs


@few(40)
@given(
    n=st.sampled_from([16, 0, 5, 8]),
    dt=mostly(_floats(1e-3, 1.0), special),
    x=mostly(st.just("same"), vector(3), junk),
    window=mostly(st.sampled_from(["hann", "rect"]), st.sampled_from(["kaiser", 3, None])),
    pad=mostly(st.integers(1, 2), st.integers(-1, 0), junk),
)
def test_random_spectra(n, dt, x, window, pad):
    with np.errstate(invalid="ignore"):
        ts = np.arange(n) * dt
        sig = np.sin(2 * np.pi * ts) if isinstance(x, str) and x == "same" else x
    try:
        s = rj.amplitude_spectrum(ts, sig, window=window, pad_factor=pad)
    except DOCUMENTED as e:
        event(f"refused: {type(e).__name__}")
        return
    amp, f = np.asarray(s.amplitude), np.asarray(s.freqs_hz)
    assert np.all(np.isfinite(amp)) and np.all(amp >= 0) and np.all(np.diff(f) > 0)
    assert f.shape[-1] == amp.shape[-1] == pad * n // 2 + 1
    try:
        p = rj.find_peaks(s, 2)
    except DOCUMENTED as e:
        event(f"refused: {type(e).__name__}")
        return
    assert len(p.freqs_hz) <= 2 and np.all(np.isfinite(p.freqs_hz))


@few(60)
@given(
    text=st.one_of(
        st.text(max_size=12), number(), junk, st.decimals(allow_nan=False, allow_infinity=False, places=4).map(str)
    )
)
def test_random_printed_numbers(text):
    try:
        v, hw = printed(text)
    except DOCUMENTED as e:
        event(f"refused: {type(e).__name__}")
        return
    assert np.isfinite(v) and np.isfinite(hw) and hw > 0


@few(60)
@given(
    value=mostly(_floats(-100, 100), special, junk),
    hw=mostly(_floats(1e-6, 1), special, junk),
    kind=mostly(st.sampled_from(["eigenvalue", "a2", "mass"]), st.sampled_from(["bogus", 3, None])),
    mode=mostly(st.sampled_from(["coupled", "fast"]), st.sampled_from(["pitch", None])),
    part=mostly(st.sampled_from(["imag", "real", "freq_hz"]), st.sampled_from(["abs", 1])),
    spin=mostly(_floats(-5, 5), special, junk),
)
def test_random_observations(value, hw, kind, mode, part, spin):
    try:
        o = Observation(value, hw, kind, mode, part, spin)
    except DOCUMENTED as e:
        event(f"refused: {type(e).__name__}")
        return
    assert np.isfinite(o.value) and o.half_width > 0 and np.isfinite(o.spin)
    assert isinstance(o.describe(), str)


@few(40)
@given(
    p=st.fixed_dictionaries(
        {k: mostly(_floats(1e-3, 1.0), special, junk) for k in ("mass", "a1", "a2", "a3", "delta")},
        optional={k: mostly(_floats(1e-3, 1.0), special, junk) for k in ("com_offset", "I11", "I22", "I33", "x")},
    ),
    inertia=mostly(st.sampled_from(["solid_ellipsoid", "semi_ellipsoid", "principal"]), st.just("cube")),
)
def test_random_identification_parameters(p, inertia):
    try:
        body = body_from_parameters(p, inertia)
    except DOCUMENTED as e:
        event(f"refused: {type(e).__name__}")
        return
    assert isinstance(body, rj.Rattleback) and body.semi_axes.shape == (3,)
