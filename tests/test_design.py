"""Inverse design (rattlejax/_design.py): constraints, convergence, gradients, errors, stage two, results."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import rattlejax as rj
from rattlejax import _design as D

FREE = ("a1", "a2", "a3", "delta")


def _independent_constraint_check(body, cons, free):
    """Re-check the physics from the Rattleback itself (not from the design's parameter vector)."""
    a = np.asarray(body.semi_axes)
    rho = np.asarray(body.radii_of_curvature)
    c = float(body.com_height)
    assert np.all(rho >= (1 + cons.stability_margin) * c * (1 - 1e-9)), (rho, c)
    for i, n in enumerate(("a1", "a2", "a3")):
        if n in free:
            lo, hi = getattr(cons, n)
            assert lo * (1 - 1e-12) <= a[i] <= hi * (1 + 1e-12)
    assert 0 < float(body.delta) < math.pi / 4
    if "delta" in free:
        assert cons.delta[0] - 1e-12 <= float(body.delta) <= cons.delta[1] + 1e-12
    J = np.asarray(body.principal_inertia)
    assert J[0] <= J[1] + J[2] and J[1] <= J[0] + J[2] and J[2] <= J[0] + J[1]
    assert abs(float(body.com_offset)) < a[2]


def test_random_feasible_targets_reach_tolerance(paper1, rng):
    cons = rj.DesignConstraints()
    targets = np.exp(rng.uniform(np.log(6.0), np.log(80.0), size=3))
    for target in targets:
        res = rj.design_for_resonance(float(target), paper1, free=FREE, constraints=cons)
        f = float(rj.predicted_resonance_hz(res.body))  # independent of the report
        assert abs(f - target) / target < 1e-4, (target, f)
        assert res.report["relative_error"] < 1e-4
        assert res.report["violated_constraints"] == []
        _independent_constraint_check(res.body, cons, FREE)
        # the loss history decreases overall and ends at the tolerance
        assert res.history[-1] < 1e-8 < res.history[0] or res.history[0] < 1e-8
        assert res.report["n_converged"] >= 1
        for n in FREE:
            lo, hi = res.report["spread"][n]
            assert lo <= res.report["params"][n] <= hi


def test_every_start_is_feasible_by_construction(rng):
    """The reparametrisation maps any z into the feasible set: h free, ratio bounds, margin."""
    cons = rj.DesignConstraints(a2_over_a1=(0.15, 0.6), a3_over_a2=(0.5, 1.0), stability_margin=0.1, h_frac=(-0.3, 0.4))
    base = D.params_from_body(rj.PRESETS["paper-I"])
    base[6:] = 0.2
    for free in (("a1", "a2", "h", "a3", "delta"), ("a2", "h"), ("a1", "a3")):
        z = jnp.asarray(rng.normal(0.0, 4.0, size=(300, len(free))))
        xs = np.asarray(D._decode_batch(z, jnp.asarray(base), free, cons.arrays(), False))
        bad = [D.check_design(x, cons, free=free)[0] for x in xs]
        assert not any(bad), (free, [b for b in bad if b][:3])
        for x in xs[:30]:
            _independent_constraint_check(D.body_from_params(jnp.asarray(x)), cons, free)
    # The check itself can fail: an unstable body is flagged.
    x = base.copy()
    x[1] = 0.9 * x[3]  # a2 < a3: roll radius of curvature below the centre-of-mass height
    viol, _ = D.check_design(x, cons, free=free)
    assert any("stability" in v for v in viol)


def test_gradient_matches_finite_differences(rng):
    """d predicted_resonance_hz / d parameter, autodiff against central differences."""
    b = rj.PRESETS["paper-I"]
    x0 = D.params_from_body(b)
    x0[2] = 0.15 * x0[3]  # a non-zero com offset h
    x0[6:] = (0.18, 0.25, 0.21)  # free principal moments, not a solid

    def f(x):
        v = jnp.stack(
            [
                rj.predicted_resonance_hz(D.body_from_params(x, "solid")),
                rj.predicted_resonance_hz(D.body_from_params(x, "free")),
            ]
        )
        return v, v

    both = jax.jit(jax.jacfwd(f, has_aux=True))  # one compilation for values and Jacobian
    J = np.asarray(both(jnp.asarray(x0))[0])

    def fj(x):
        return both(x)[1]

    names = ("a1", "a2", "h", "a3", "delta", "k1", "k2", "k3")
    for n in names:
        i = D._IDX[n]
        eps = 1e-6 * max(abs(x0[i]), 1e-3)
        xp, xm = x0.copy(), x0.copy()
        xp[i] += eps
        xm[i] -= eps
        fd = (np.asarray(fj(jnp.asarray(xp))) - np.asarray(fj(jnp.asarray(xm)))) / (2 * eps)
        rows = (0, 1) if not n.startswith("k") else (1,)
        for r in rows:
            assert abs(J[r, i] - fd[r]) <= 1e-6 * abs(fd[r]) + 1e-9, (n, r, J[r, i], fd[r])
        assert np.all(np.abs(fd[list(rows)]) > 0), n  # every free parameter moves the resonance
    # Mass does not enter (every term scales with M): zero gradient.
    assert abs(J[0, D._IDX["mass"]]) < 1e-9 and abs(J[1, D._IDX["mass"]]) < 1e-9
    # The optimiser's closed-form surrogate has the same value and gradient.
    f_free = float(fj(jnp.asarray(x0))[1])
    body = D.body_from_params(jnp.asarray(x0), "free")
    label = abs(float(D.resonance_closed_form(body, True)) - f_free) < abs(
        float(D.resonance_closed_form(body, False)) - f_free
    )
    assert abs(float(D.resonance_closed_form(body, label)) - f_free) < 1e-12 * f_free
    g_sur = jax.grad(lambda x: D.resonance_closed_form(D.body_from_params(x, "free"), label))(jnp.asarray(x0))
    np.testing.assert_allclose(np.asarray(g_sur), J[1], rtol=1e-9, atol=1e-9)


def test_infeasible_target_names_the_binding_bound(paper1):
    cons = rj.DesignConstraints()
    with pytest.raises(ValueError, match=r"not reachable.*a3 at its lower box bound"):
        rj.design_for_resonance(20000.0, paper1, free=FREE, constraints=cons)
    with pytest.raises(ValueError, match=r"not reachable.*upper box bound"):
        rj.design_for_resonance(0.3, paper1, free=FREE, constraints=cons)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(free=("a1", "bogus")), "unknown parameter 'bogus'"),
        (dict(free=("a1",), fixed=("a1",)), "both as free and as fixed"),
        (dict(free=("k1",)), "inertia='free'"),
        (dict(free=("a1",), constraints=dict(delta=(0.1, 1.0))), r"constraints.delta"),
        (dict(free=("mass",), constraints=dict(density=1200.0)), "mass cannot be free"),
        (dict(free=()), "at least one"),
    ],
)
def test_bad_input_is_a_clear_error(kwargs, match):
    with pytest.raises(ValueError, match=match):
        rj.design_for_resonance(25.0, **kwargs)


def test_bad_target_is_a_clear_error():
    for t in (-3.0, 0.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="target_hz"):
            rj.design_for_resonance(t)


def test_peak_estimate_is_argmax_in_the_sharp_limit():
    f = jnp.linspace(10.0, 20.0, 11)
    s = jnp.exp(-((f - 14.0) ** 2))
    fh, sh = rj.peak_estimate(s, f, temperature=1e-3)
    assert abs(float(fh) - 14.0) < 1e-6 and abs(float(sh) - 1.0) < 1e-6


# Stage two at 25 Hz: one linear design and one two-stage design (peak only), shared by
# the stage-two tests (the compiled programs are shared too: every refinement uses 9
# lanes, and every verification the same 33-lane grid over 4 s, conservative or with drag).
T25 = 25.0
NL_KW = dict(n_lanes=9, horizon_cycles=50.0)
GRID = np.linspace(0.8, 1.2, 33) * T25  # step 0.25 Hz; wide enough for the 80 % width


@pytest.fixture(scope="module")
def lin25(paper1):
    return rj.design_for_resonance(T25, paper1, free=FREE)


@pytest.fixture(scope="module")
def nl25(paper1):
    return rj.design_for_resonance(T25, paper1, free=FREE, stage="nonlinear", nonlinear_options=dict(steps=3, **NL_KW))


def _assert_body_is_the_stage_two_design(res, v, lin25):
    """`.body` of a two-stage result is the stage-two design: its independently swept peak
    (`v`, a verification sweep of `res.body` on GRID) is on the target within one grid step,
    and it is not the stage-one body, which is `lin25`'s design."""
    assert res.stage == "nonlinear" and list(res.stages) == ["linear", "nonlinear"]
    nl, lin = res.stages["nonlinear"], res.stages["linear"]
    assert res.body is nl.body and res.nonlinear is nl and res.linear is lin
    assert (res.predicted_hz, res.peak_hz, res.report, res.history) == (
        nl.predicted_hz,
        nl.peak_hz,
        nl.report,
        nl.history,
    )
    assert abs(float(rj.predicted_resonance_hz(res.body)) - res.predicted_hz) < 1e-9 * res.predicted_hz
    # the independent sweep of `.body` peaks at the target, within one grid step (the docs' tolerance)
    assert np.all(v.ok)
    assert abs(v.peak_hz - T25) <= v.grid_step_hz + 1e-9, (v.peak_hz, v.spin)
    # ... and `.body` is not the stage-one body, which is the linear design itself
    p_nl, p_lin = D.params_from_body(res.body), D.params_from_body(lin.body)
    np.testing.assert_allclose(p_lin, D.params_from_body(lin25.body), rtol=1e-12)
    free = [D._IDX[n] for n in res.free]
    assert np.max(np.abs(p_nl[free] / p_lin[free] - 1.0)) > 1e-3, (p_nl, p_lin)
    assert abs(lin.predicted_hz - T25) < 1e-4 * T25 and abs(nl.predicted_hz - T25) > 1e-2 * T25
    # stage one's simulated peak (the coarse sweep stage two starts from) is below the target
    assert lin.peak_hz == nl.initial_peak_hz < T25 - v.grid_step_hz
    # the summary names the stage `.body` is, its predicted resonance and simulated peak
    text = str(res)
    assert text == res.summary() == repr(res)
    first = text.splitlines()[0]
    assert "stages['nonlinear']" in first and f"{nl.predicted_hz:.6g} Hz" in first and f"{nl.peak_hz:.6g} Hz" in first
    assert f"{lin.predicted_hz:.6g} Hz" in text and f"{lin.peak_hz:.6g} Hz" in text


def test_linear_result_is_one_frozen_stage(lin25):
    """A stage-one result: `.body` is stages["linear"], no simulated peak, nothing can be changed."""
    res = lin25
    assert res.stage == "linear" and list(res.stages) == ["linear"] and res.nonlinear is None
    assert res.body is res.stages["linear"].body is res.linear.body
    assert res.peak_hz is None and res.linear.peak_hz is None
    assert abs(float(rj.predicted_resonance_hz(res.body)) - T25) / T25 < 1e-4
    assert res.predicted_hz == res.linear.predicted_hz and res.report is res.linear.report
    assert (res.target_hz, res.free, res.g) == (T25, FREE, 9.81)
    first = str(res).splitlines()[0]
    assert "stages['linear']" in first and f"{res.predicted_hz:.6g} Hz" in first and "not simulated" in first
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.nonlinear = res.linear
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.linear.body = None
    with pytest.raises(TypeError):
        res.stages["nonlinear"] = res.linear
    for arr in (res.linear.z, res.linear.history, res.linear.starts_params):
        with pytest.raises(ValueError, match="read-only"):
            arr[0] = 0.0
    with pytest.raises(TypeError, match="DesignResult"):
        rj.refine_simulated_peak(res.body)


@pytest.mark.slow
def test_nonlinear_stage_places_the_simulated_peak(lin25, nl25):
    """Small fast case: stage two, then an independent sweep peaks within one grid step."""
    target, lin, nl = T25, lin25, nl25
    assert nl.report["violated_constraints"] == []
    _independent_constraint_check(nl.body, lin.constraints, lin.free)
    assert abs(nl.peak_hz - target) / target < 1e-3
    # The simulated peak sits below the linear prediction (softening).
    assert nl.predicted_hz > target * 1.02
    v = rj.verification_sweep(nl.body, GRID, t1=4.0)
    _assert_body_is_the_stage_two_design(nl, v, lin25)
    # The linear design's own peak is more than a grid step below the target.
    v0 = rj.verification_sweep(lin.body, GRID, t1=4.0)
    assert v0.peak_hz < target - v0.grid_step_hz


@pytest.mark.slow
def test_nonlinear_stage_with_paper_drag(lin25, nl25):
    """drag=paper_drag("cgs") enters the design sweep, and the drag design's peak is on target."""
    drag = rj.paper_drag("cgs")
    # A two-stage result is refined again from its stage one (here: lin25's design).
    dr = rj.refine_simulated_peak(nl25, steps=3, drag=drag, **NL_KW)
    assert dr.report["violated_constraints"] == [] and dr.report["drag"] is not None
    _independent_constraint_check(dr.body, lin25.constraints, lin25.free)
    assert abs(dr.peak_hz - T25) / T25 < 1e-3
    # Drag reached the simulation: the same start spins less and the design moves.
    assert dr.history[0]["peak_spin"] < nl25.history[0]["peak_spin"] * (1 - 5e-4)
    assert abs(dr.predicted_hz - nl25.predicted_hz) > 1e-3
    v = rj.verification_sweep(dr.body, GRID, t1=4.0, drag=drag)
    _assert_body_is_the_stage_two_design(dr, v, lin25)
    v_cons = rj.verification_sweep(dr.body, GRID, t1=4.0)
    assert np.nanmax(v.spin) < np.nanmax(v_cons.spin)  # drag dissipates


def test_width_estimates_against_a_known_curve():
    """Soft width -> grid width at low threshold temperature; interpolated width exact on a tent."""
    f = jnp.linspace(10.0, 20.0, 101)
    s = jnp.maximum(1.0 - jnp.abs(f - 15.0) / 2.0, 0.0) + 0.01  # tent, half width 2 Hz at its base
    w = float(rj.width_estimate(s, f, temperature=1e-3, threshold_temperature=1e-4))
    exact = 2.0 * 2.0 * (1.0 - (0.5 * 1.01 - 0.01))  # full width at half of the peak 1.01
    assert abs(w - exact) <= 0.1 + 1e-9  # one grid step
    assert abs(rj.resonance_width(np.asarray(f), np.asarray(s)) - exact) < 1e-9
    assert abs(rj.resonance_width(np.asarray(f), np.asarray(s), level=0.8) - 4.0 * (1 - (0.8 * 1.01 - 0.01))) < 1e-9
    assert math.isnan(rj.resonance_width(np.asarray(f[:60]), np.asarray(s[:60]) * 0 + 1.0))  # not resolved
    with pytest.raises(ValueError, match="level"):
        rj.resonance_width(np.asarray(f), np.asarray(s), level=1.5)


@pytest.mark.slow
def test_bandwidth_objective_widens_the_resonance_at_fixed_peak(lin25, nl25):
    """objective="bandwidth": a wider resonance (independent sweep), the peak still on target."""
    kw = dict(NL_KW, window=0.1, width_level=0.8)
    for bad, match in ((dict(objective="width"), "objective"), (dict(width_level=1.0), "width_level")):
        with pytest.raises(ValueError, match=match):
            rj.refine_simulated_peak(lin25, **bad)
    bw = rj.refine_simulated_peak(lin25, steps=2, objective="bandwidth", spin_weight=0.1, **kw)
    assert bw.report["violated_constraints"] == [] and not bw.report["width_saturated"]
    _independent_constraint_check(bw.body, lin25.constraints, lin25.free)
    assert abs(bw.peak_hz - T25) / T25 < 1e-3
    v_bw = rj.verification_sweep(bw.body, GRID, t1=4.0, width_level=0.8)
    v_pk = rj.verification_sweep(nl25.body, GRID, t1=4.0, width_level=0.8)
    assert np.all(v_pk.ok)
    _assert_body_is_the_stage_two_design(bw, v_bw, lin25)
    assert abs(v_pk.peak_hz - T25) <= v_pk.grid_step_hz + 1e-9
    assert np.isfinite(v_bw.width_hz) and np.isfinite(v_pk.width_hz)
    assert v_bw.width_hz > 1.15 * v_pk.width_hz, (v_bw.width_hz, v_pk.width_hz)


def test_cli_rejects_bad_input_before_compiling(capsys):
    from rattlejax.cli import main

    assert main(["design", "--target-hz", "-5"]) == 2
    assert "--target-hz" in capsys.readouterr().err
    assert main(["design", "--target-hz", "30", "--free", "a1,wings"]) == 2
    assert "unknown parameter 'wings'" in capsys.readouterr().err
    assert main(["design", "--target-hz", "30", "--objective", "bandwidth", "--width-level", "1.2"]) == 2
    assert "--width-level" in capsys.readouterr().err


@pytest.mark.slow
def test_spin_objective_raises_resonant_spin_at_fixed_peak(lin25, nl25):
    """objective="spin" (through design_for_resonance): more spin at the target, the peak still on it."""
    target, lin, base = T25, lin25, nl25
    up = rj.design_for_resonance(
        T25,
        rj.PRESETS["paper-I"],
        free=FREE,
        stage="nonlinear",
        nonlinear_options=dict(steps=6, objective="spin", spin_weight=0.2, **NL_KW),
    )
    assert up.report["objective"] == "spin"
    assert up.report["violated_constraints"] == []
    _independent_constraint_check(up.body, lin.constraints, lin.free)
    assert abs(up.peak_hz - target) / target < 1e-3
    v_up = rj.verification_sweep(up.body, GRID, t1=4.0)
    v_base = rj.verification_sweep(base.body, GRID, t1=4.0)
    _assert_body_is_the_stage_two_design(up, v_up, lin25)
    assert np.nanmax(v_up.spin) > 1.5 * np.nanmax(v_base.spin), (np.nanmax(v_up.spin), np.nanmax(v_base.spin))
