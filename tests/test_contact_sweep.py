"""sweep(..., contact=CoulombContact(mu, restitution)): contact lanes against simulate, the
rolling sweep below g, the lift-off closed form, a failed (Painleve) lane, the error
estimate and its sensitivity flag, and bad input.

Every contact sweep here has the same static configuration (paper-I as the one body,
`paper_drag("cgs")`, a window, the default step limit, chunks of two lanes), so the lane
program is compiled once for the file; mu, restitution, tolerances, frequencies,
amplitudes and initial states are traced.
"""

import numpy as np
import pytest

import rattlejax as rj
from rattlejax import _contact as C
from rattlejax import _contact_sweep as CS
from rattlejax._integrate import _code

G = 9.81
REST = np.array([0.0, 0.0, 0.0, 0.0, 0.0, -1.0])


@pytest.fixture(autouse=True, scope="module")
def _drop_programs_after_module():
    """The contact programs are large and no other module uses them: free them at the end."""
    yield
    import gc

    import jax

    jax.clear_caches()
    gc.collect()


def csweep(freqs, A, mu=0.3, e=0.0, t1=0.3, window=None, **kw):
    window = (t1 / 2, t1) if window is None else window
    return rj.sweep(
        rj.PRESETS["paper-I"],
        np.asarray(freqs, float),
        accel_amplitude=A,
        t1=t1,
        drag=rj.paper_drag("cgs"),
        window=window,
        contact=rj.CoulombContact(mu, e),
        progress=False,
        executor=None,
        **kw,
    )


def fractions_from_transitions(transitions, t1, first="rolling"):
    """Time in each mode from the list of (time, from, to): an independent computation of
    the fractions the lane accumulates step by step."""
    spent = {"rolling": 0.0, "slipping": 0.0, "flight": 0.0}
    t, mode = 0.0, first
    for tt, a, b in transitions:
        assert a == mode
        spent[a] += tt - t
        t, mode = tt, b
    spent[mode] += t1 - t
    return {k: v / t1 for k, v in spent.items()}


def test_a_hopping_lane_agrees_with_simulate():
    """1.5 g, 18 Hz, mu 0.3, e 0.3 (slip, flight, impacts): the lane's fractions sum to 1 and
    equal the time between simulate's transitions (same tolerances; simulate saves on a
    grid, which moves its steps: the two agree to 3e-6 of the run), and so do its impacts,
    first lift-off and slip, mode changes of each kind and spin; its window mean is the
    trapezoid rule's on that grid, and the mode per saved time gives the same fractions to
    its spacing."""
    t1, f, A = 0.3, 18.0, 1.5 * G
    ds = csweep([f], A, mu=0.3, e=0.3, t1=t1)
    lane = ds.isel(freq=0)
    fr = {m: float(lane[f"fraction_{m}"]) for m in ("rolling", "slipping", "flight")}
    assert sum(fr.values()) == pytest.approx(1.0, abs=1e-12)
    assert min(fr.values()) > 0.01  # all three modes
    model = rj.Model(
        rj.PRESETS["paper-I"], rj.Sinusoid(A, f), rj.paper_drag("cgs"), contact=rj.CoulombContact(0.3, 0.3)
    )
    sol = rj.simulate(model, rj.upright_state(), t1, n_save=1501, rtol=1e-8, atol=1e-10, max_steps=CS.DEFAULT_MAX_STEPS)
    ref = fractions_from_transitions(sol.transitions, t1)
    for m in fr:
        assert fr[m] == pytest.approx(ref[m], abs=3e-5), m
    assert int(lane.impacts) == int(sol.impacts) > 0
    assert float(lane.first_lift_off) == pytest.approx(float(sol.first_lift_off), abs=1e-6)
    assert float(lane.first_slip) == pytest.approx(float(sol.first_slip), abs=1e-6)
    for a, b in CS.KINDS:
        n = sum(1 for _, x, y in sol.transitions if (x, y) == (C.MODES[a], C.MODES[b]))
        assert int(lane[f"changes_{C.MODES[a]}_to_{C.MODES[b]}"]) == n
    assert float(lane.spin_t1) == pytest.approx(float(sol.spin[-1]), abs=1e-3)
    ts, spin, modes = np.asarray(sol.ts), np.asarray(sol.spin), np.asarray(sol.mode_names)
    inw = ts >= t1 / 2
    assert float(lane.spin) == pytest.approx(np.trapezoid(spin[inw], ts[inw]) / (t1 / 2), abs=2e-3)
    for m in fr:
        assert np.mean(modes == m) == pytest.approx(fr[m], abs=0.01), m


def test_below_g_with_large_mu_the_contact_sweep_is_the_rolling_sweep():
    """3 m/s^2, mu 10: every lane rolls all the time, never slips, lifts or lands, and its
    spin at t1 equals the rolling sweep's to tolerance (its window mean, an integral of the
    dense output, the rolling sweep's sample mean to the sampling's error). With
    RollingContact the sweep is the rolling sweep, bit for bit."""
    freqs, t1 = [14.0, 18.0], 0.5
    ds = csweep(freqs, 3.0, mu=10.0, t1=t1)
    kw = dict(t1=t1, drag=rj.paper_drag("cgs"), window=(t1 / 2, t1), progress=False, executor=None)
    ref = rj.sweep(rj.PRESETS["paper-I"], np.array(freqs), accel_amplitude=3.0, **kw)
    np.testing.assert_allclose(ds.fraction_rolling.values, 1.0, rtol=1e-12)
    assert np.all(ds.impacts.values == 0) and not ds.lift_off.any() and not ds.failed.any()
    assert np.all(np.isnan(ds.first_slip.values)) and np.all(np.isnan(ds.first_lift_off.values))
    np.testing.assert_allclose(ds.spin_t1.values, ref.spin_t1.values, atol=1e-5)
    np.testing.assert_allclose(ds.spin.values, ref.spin.values, atol=2e-3)
    same = rj.sweep(rj.PRESETS["paper-I"], np.array(freqs), accel_amplitude=3.0, contact=rj.RollingContact(), **kw)
    for k in ref.data_vars:
        np.testing.assert_array_equal(same[k].values, ref[k].values)


def test_a_body_at_rest_lifts_off_where_apparent_gravity_turns_negative():
    """From rest on a platform at 2 g the first flight starts at arccos(-g/A) / (2 pi f)
    (to 1e-7 at the sweep's rtol 1e-8)."""
    freqs, A = np.array([5.0, 18.0]), 2 * G
    ds = csweep(freqs, A, y0=REST, t1=0.1)
    expected = np.arccos(-G / A) / (2 * np.pi * freqs)
    np.testing.assert_allclose(ds.first_lift_off.values, expected, rtol=1e-7)
    assert ds.lift_off.all() and (ds.fraction_flight.values > 0).all()


def test_a_lane_stopped_by_the_painleve_paradox_is_reported_not_dropped():
    """mu 10 at 20 m/s^2, 22 Hz (rtol 1e-10 and largest step 1/180 s, as in
    tests/test_contact.py): the slip reaches the Painleve paradox and the lane stops there:
    kept, with its status, the painleve flag and NaN spin; the lane beside it (3 m/s^2) is
    fine."""
    ds = csweep(
        [18.0, 22.0], np.array([3.0, 20.0]), mu=10.0, t1=0.5, dtmax_periods=0.1 * 22 / 18, rtol=1e-10, atol=1e-12
    )
    bad, good = ds.sel(freq=22.0), ds.sel(freq=18.0)
    assert int(bad.status) == _code(rj.LaneStatus.dt_min_reached)
    assert bool(bad.failed) and bool(bad.painleve) and bool(bad.invalid)
    assert np.isnan(float(bad.spin)) and np.isnan(float(bad.spin_error))
    assert 0 < float(bad.t_end) < 0.5
    assert int(good.status) == 0 and not bool(good.painleve) and np.isfinite(float(good.spin))


def test_the_estimate_bounds_a_converged_lane_and_flags_a_chaotic_one():
    """A lane that lands twice and then stays on the platform (1.2 g, 12 Hz, e 0.3): its
    spin_error bounds the error against a lane at rtol 1e-12. A lane that keeps hopping
    (2 g, 12 and 18 Hz, e 0, 3 s) takes another mode sequence at the companion's
    tolerance: sensitive, with no spin_error."""
    t1 = 1.0
    ds = csweep([12.0], 1.2 * G, e=0.3, t1=t1, tol=1e-2)
    ref = csweep([12.0], 1.2 * G, e=0.3, t1=t1, rtol=1e-12, atol=1e-14)
    err = float(ds.spin_error[0])
    assert not bool(ds.sensitive[0]) and bool(ds.tol_met[0])
    assert abs(float(ds.spin[0]) - float(ref.spin[0])) <= err
    hop = csweep([12.0, 18.0], 2 * G, e=0.0, t1=3.0, tol=1e-2)
    assert hop.sensitive.all() and np.isnan(hop.spin_error.values).all()
    assert np.all(hop.estimate_flags.values & 1)  # the mode sequence differs


def test_bad_input_names_the_parameter():
    body = rj.PRESETS["paper-I"]
    f = np.array([18.0])

    def go(**kw):
        kw = {"accel_amplitude": 15.0, "contact": rj.CoulombContact(0.3), **kw}
        return rj.sweep(body, f, progress=False, executor=None, **kw)

    with pytest.raises(ValueError, match="mu must be finite and >= 0"):
        go(contact=rj.CoulombContact(-0.1))
    with pytest.raises(ValueError, match=r"restitution must be in \[0, 1\]"):
        go(contact=rj.CoulombContact(0.3, 1.5))
    with pytest.raises(ValueError, match="accel_amplitude must be finite and > 0"):
        go(accel_amplitude=0.0)
    with pytest.raises(ValueError, match="displacement_amplitude must be finite and > 0"):
        go(displacement_amplitude=-1e-3)
    with pytest.raises(ValueError, match="method, steps_per_period do not apply with contact=CoulombContact"):
        go(method="rk4", steps_per_period=20.0)
    with pytest.raises(ValueError, match="friction_limit does not apply"):
        go(friction_limit=0.5)
    with pytest.raises(ValueError, match="rtol must be finite and > 0"):
        go(rtol=0.0)
    with pytest.raises(ValueError, match="window must be"):
        go(window=(2.0, 1.0))
    with pytest.raises(TypeError, match="contact must be"):
        go(contact="coulomb")
    # below g the rolling sweep still refuses amplitudes >= g, and says what to use instead
    with pytest.raises(ValueError, match="above g, use rattlejax.CoulombContact"):
        rj.sweep(body, f, accel_amplitude=15.0, progress=False)


def test_the_harvester_refuses_a_coulomb_contact():
    body = rj.PRESETS["paper-I"]
    with pytest.raises(ValueError, match="harvest with contact=CoulombContact is not built yet"):
        rj.harvest(body, rj.Sinusoid(3.0, 18.0), load=1e-6, t1=1.0, t_avg=0.5, contact=rj.CoulombContact(0.3))
    with pytest.raises(ValueError, match="harvest_dataset with contact=CoulombContact is not built yet"):
        rj.harvest_dataset(body, [18.0], [3.0], [1e-6], t1=1.0, t_avg=0.5, contact=rj.CoulombContact(0.3))
    with pytest.raises(TypeError, match="contact must be"):
        rj.harvest(body, rj.Sinusoid(3.0, 18.0), load=1e-6, t1=1.0, t_avg=0.5, contact="coulomb")
