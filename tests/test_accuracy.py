"""The per-lane error estimate, refinement and sensitivity of `sweep` (rattlejax._accuracy).

Checked where it matters: on bodies that are not presets, near their spin resonance, at
three tolerances, against tight adaptive references whose own convergence is checked.
"""

import numpy as np
import pytest

import rattlejax as rj
from rattlejax import _accuracy

#: Bodies that are not presets (two solid ellipsoids and one with its own inertia).
BODIES = {
    "thin": rj.Rattleback.solid_ellipsoid(0.05, (0.06, 0.012, 0.008), 0.15, 0.002),
    "light": rj.Rattleback.solid_ellipsoid(0.02, (0.04, 0.015, 0.01), 0.3, -0.002),
    "inertia": rj.Rattleback(0.1, (0.08, 0.02, 0.012), (1.3e-5, 1.2e-4, 1.3e-4), 0.08, 0.003),
}
REL_FREQS = np.array([0.84, 0.9, 0.96, 1.02] * 2)
#: each frequency at 1 m/s^2 (lanes that can be computed to 1e-8) and 3 m/s^2 (many sensitive)
ACCEL = np.repeat([1.0, 3.0], 4)
TOLS = (1e-4, 1e-6, 1e-8)
KW = dict(accel_amplitude=ACCEL, t1=10.0, progress=False)
#: one adaptive program for every body (the default max_steps depends on the frequencies)
REF_KW = dict(method="dopri8", max_steps=400_000, **KW)


@pytest.fixture(scope="module")
def references():
    """Per body: frequencies, an rtol 1e-12 and an rtol 1e-13 Dopri8 spin at t1."""
    out = {}
    for name, body in BODIES.items():
        f = float(rj.predicted_resonance_hz(body)) * REL_FREQS
        r12 = rj.sweep(body, f, rtol=1e-12, atol=1e-14, **REF_KW).spin.values
        r13 = rj.sweep(body, f, rtol=1e-13, atol=1e-15, **REF_KW).spin.values
        out[name] = (f, r12, r13)
    return out


@pytest.fixture(scope="module")
def sweeps(references):
    """`sweep(tol=T)` of every body at every tolerance."""
    return {(name, tol): rj.sweep(BODIES[name], references[name][0], tol=tol, **KW) for name in BODIES for tol in TOLS}


@pytest.mark.parametrize("tol", TOLS)
def test_tol_met_lanes_are_within_tol_of_a_converged_reference(references, sweeps, tol):
    checked = 0
    for name, (f, r12, r13) in references.items():
        ds = sweeps[(name, tol)]
        converged = np.abs(r12 - r13) < tol / 10
        err = np.abs(ds.spin.values - r12)
        met = ds.tol_met.values
        assert np.all(err[met & converged] <= tol), (name, f[met & converged], err[met & converged])
        # no lane that misses tol says it met it
        assert not np.any(met & converged & (err > tol))
        # the estimate is an estimate of this lane's error: never far below it
        est = ds.spin_error.values
        assert np.all(err[met & converged] <= np.maximum(est[met & converged], tol / 1e3) * 3), name
        # every lane is accounted for: met, or flagged with a reason
        codes = ds.accuracy.values
        assert set(np.unique(codes)) <= {_accuracy.MET, _accuracy.NOT_MET, _accuracy.SENSITIVE}
        assert np.array_equal(met, codes == _accuracy.MET)
        checked += int((met & converged).sum())
    assert checked >= 8, "too few lanes met tol to test anything"


@pytest.mark.parametrize("tol", TOLS)
def test_lanes_whose_references_disagree_are_flagged_sensitive(references, sweeps, tol):
    for name, (f, r12, r13) in references.items():
        ds = sweeps[(name, tol)]
        diverged = np.abs(r12 - r13) >= tol / 10
        assert np.all(ds.sensitive.values[diverged]), (name, f[diverged], ds.accuracy.values[diverged])
        assert np.all(ds.lyapunov.values[diverged] > 0), name
        assert not np.any(ds.tol_met.values[diverged])


def test_refinement_is_needed_off_paper_i_and_reaches_tol(sweeps, references):
    """Off paper-I the first guess misses tol on some lanes (the case the estimate exists for);
    refining brings every non-sensitive lane to tol, with more steps."""
    ds = sweeps[("inertia", 1e-6)]
    refined = ds.refinements.values > 0
    assert refined.any()
    ok = refined & ~ds.sensitive.values
    assert ok.any()
    assert np.all(ds.tol_met.values[ok])
    first = rj.sweep(BODIES["inertia"], references["inertia"][0], tol=1e-6, refine=False, **KW)
    assert np.all(ds.num_steps.values[refined] > first.num_steps.values[refined])
    assert np.all(first.spin_error.values[refined] > 1e-6)
    assert not first.tol_met.values[refined].any()


def test_lyapunov_exponent_matches_two_nearby_trajectories():
    """The tangent's growth against the separation of two trajectories started 1e-8 apart,
    integrated on the same steps as the companion that carries the tangent (their separation
    kept near 1e-5, in the linear range and far above round-off)."""
    body = BODIES["inertia"]
    f = float(rj.predicted_resonance_hz(body)) * np.array([0.9, 1.02])
    spp = 16.0
    kw = dict(KW, accel_amplitude=3.0)
    ds = rj.sweep(body, f, steps_per_period=spp, method="fixed-dopri8", lyapunov=True, refine=False, **kw)
    from rattlejax._sweep import _TANGENT

    v = np.asarray(_TANGENT)
    y0 = np.asarray(rj.upright_state())
    for i, fi in enumerate(f):
        growth = float(ds.lyapunov.values[i]) * 10.0
        eps = 1e-5 * np.exp(-growth)
        n = int(ds.num_steps.values[i]) // _accuracy.COARSE_RATIO
        model = rj.Model(body, rj.Sinusoid(3.0, fi))
        st = rj.Fixed(n, "dopri8")
        ya = rj.integrate(y0, t1=10.0, args=model, stepping=st).y1
        yb = rj.integrate(y0 + eps * v, t1=10.0, args=model, stepping=st).y1
        growth_fd = np.log(np.linalg.norm(np.asarray(yb) - np.asarray(ya)) / eps)
        assert growth > 5.0  # a lane with real growth
        np.testing.assert_allclose(growth, growth_fd, atol=0.05)


def test_auto_step_rule_is_pinned_to_its_model():
    """`method="auto"`'s first guess: 8 (1.35e-5 / tol)^(1/8) steps per period, 4.6 to 128."""
    for tol, spp in ((1e-4, 6.2288), (1e-6, 11.0766), (1e-8, 19.6971), (1e-2, 4.6), (1e-12, 62.29)):
        assert rj.method_for_tol(tol)[:2] == ("fixed-dopri8", pytest.approx(spp, rel=2e-4)), tol
    # the estimate of a Dopri8 lane: |fine - coarse| / (2^5 - 1)
    assert _accuracy.estimate(1.0 + 31e-6, 1.0, "dopri8") == pytest.approx(1e-6)


def test_paper_i_default_sweep_needs_no_refinement(paper1):
    """The first guess is fitted on paper-I: its default sweep meets tol in one pass."""
    ds = rj.sweep(paper1, np.linspace(0.5, 38, 24), progress=False)
    assert bool(ds.tol_met.all()) and int(ds.refinements.max()) == 0
    assert float(ds.spin_error.max()) <= 1e-6


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(tol="1e-6"), "tol"),
        (dict(tol=0.0), "tol"),
        (dict(tol=1e-14), "tol"),
        (dict(tol=float("nan")), "tol"),
        (dict(refine="yes"), "refine"),
        (dict(lyapunov=1), "lyapunov"),
    ],
)
def test_bad_accuracy_options_raise(paper1, kw, match):
    with pytest.raises((TypeError, ValueError), match=match):
        rj.sweep(paper1, [18.0], progress=False, **kw)


@pytest.mark.parametrize("tol", TOLS)
def test_sensitive_is_the_documented_rule(sweeps, tol):
    """Where the Lyapunov exponent is known, a lane is sensitive exactly when a perturbation
    of 5e-11 grows past tol by t1 (docs/accuracy.md), and its exponent is the tangent's
    growth over the 10 s lane."""
    seen = 0
    for name in BODIES:
        ds = sweeps[(name, tol)]
        lam = ds.lyapunov.values
        known = np.isfinite(lam)
        rule = lam[known] * 10.0 + np.log(_accuracy.SENSITIVE_DELTA) >= np.log(tol)
        np.testing.assert_array_equal(ds.sensitive.values[known], rule, err_msg=name)
        assert not ds.sensitive.values[~known].any()
        seen += int(rule.sum()) + int((~rule).sum())
    assert _accuracy.SENSITIVE_DELTA == 5e-11
    assert seen >= 6


def test_perturbed_states_are_unit_tilts_a_set_distance_away():
    y0 = np.asarray(rj.upright_state())[None]
    a = _accuracy.perturbed_states(y0, [3])
    assert a.shape == (1, _accuracy.ENSEMBLE_SIZE - 1, 6)
    np.testing.assert_allclose(np.linalg.norm(a[0, :, 3:], axis=1), 1.0, rtol=0, atol=1e-15)
    d = np.abs(a[0, :, 3:5] - y0[0, 3:5])
    assert 1e-9 < d.max() < 10 * _accuracy.ENSEMBLE_DELTA and np.all(a[0, :, :3] == y0[0, :3])
    np.testing.assert_array_equal(a, _accuracy.perturbed_states(y0, [3]))  # seeded by the lane
    assert not np.array_equal(a, _accuracy.perturbed_states(y0, [4]))
    mean, sem, spread = _accuracy.ensemble_summary(np.array([[1.0, 2.0, 3.0, 6.0]]))
    assert mean[0] == 3.0 and spread[0] == pytest.approx(np.std([1, 2, 3, 6], ddof=1)) and sem[0] == spread[0] / 2


@pytest.mark.slow
def test_a_sensitive_window_mean_is_an_ensemble_mean_with_its_error():
    """With `window=`, a sensitive lane reports the mean of the window mean over its own run
    and `ENSEMBLE_SIZE - 1` perturbed initial states, `spin_spread` their standard deviation
    and `spin_error` its standard error; each member recomputed alone gives the same numbers.
    Lanes that are not sensitive keep their own run and have no spread."""
    body = rj.Rattleback.solid_ellipsoid(0.05, (0.06, 0.012, 0.008), 0.15, 0.002)  # not a preset
    f = float(rj.predicted_resonance_hz(body)) * np.array([0.9, 1.03])
    kw = dict(accel_amplitude=3.0, t1=20.0, window=(5.0, 20.0), method="fixed-dopri8", steps_per_period=12)
    ds = rj.sweep(body, f, tol=1e-3, lyapunov=True, refine=False, progress=False, **kw)
    sens = ds.sensitive.values
    assert sens.tolist() == [True, False], ds.lyapunov.values
    spread, err = ds.spin_spread.values, ds.spin_error.values
    assert np.isfinite(spread[0]) and np.isnan(spread[1])
    assert err[0] == pytest.approx(spread[0] / np.sqrt(_accuracy.ENSEMBLE_SIZE), rel=1e-12)
    y0 = np.asarray(rj.upright_state())
    members = [y0, *_accuracy.perturbed_states(y0[None], [0])[0]]
    w = [float(rj.sweep(body, f[:1], y0=y, progress=False, **kw).spin[0]) for y in members]
    assert float(ds.spin[0]) == pytest.approx(np.mean(w), rel=1e-12, abs=1e-12)
    assert spread[0] == pytest.approx(np.std(w, ddof=1), rel=1e-12)
    assert spread[0] > 10 * err[1]  # a spread far beyond the integration error of a quiet lane
    plain = rj.sweep(body, f[1:], progress=False, **kw)
    assert float(ds.spin[1]) == float(plain.spin[0])
