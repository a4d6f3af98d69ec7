"""Inverse design (rattlejax/_design.py): constraints, convergence, gradients, errors, stage two."""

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
    cons = rj.DesignConstraints(
        a2_over_a1=(0.15, 0.6), a3_over_a2=(0.5, 1.0), stability_margin=0.1, h_frac=(-0.3, 0.4)
    )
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
    label = abs(float(D.resonance_closed_form(body, True)) - f_free) < abs(float(D.resonance_closed_form(body, False)) - f_free)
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


@pytest.mark.slow
def test_nonlinear_stage_places_the_simulated_peak(paper1):
    """Small fast case: stage two, then an independent sweep peaks within one grid step."""
    target = 25.0
    lin = rj.design_for_resonance(target, paper1, free=FREE)
    nl = rj.refine_simulated_peak(lin, steps=3, n_lanes=9, horizon_cycles=50.0)
    assert nl.report["violated_constraints"] == []
    _independent_constraint_check(nl.body, lin.constraints, lin.free)
    assert abs(nl.peak_hz - target) / target < 1e-3
    # The simulated peak sits below the linear prediction (softening).
    assert nl.predicted_hz > target * 1.02
    grid = np.linspace(0.96, 1.04, 9) * target
    v = rj.verification_sweep(nl.body, grid, t1=4.0)
    assert np.all(v.ok)
    assert abs(v.peak_hz - target) <= v.grid_step_hz + 1e-9, (v.peak_hz, v.spin)
    # The linear design's own peak is more than a grid step below the target.
    v0 = rj.verification_sweep(lin.body, grid, t1=4.0)
    assert v0.peak_hz < target - v0.grid_step_hz


def test_cli_rejects_bad_input_before_compiling(capsys):
    from rattlejax._cli import main

    assert main(["design", "--target-hz", "-5"]) == 2
    assert "--target-hz" in capsys.readouterr().err
    assert main(["design", "--target-hz", "30", "--free", "a1,wings"]) == 2
    assert "unknown parameter 'wings'" in capsys.readouterr().err


@pytest.mark.slow
def test_spin_objective_raises_resonant_spin_at_fixed_peak(paper1):
    """objective="spin": more spin at the target, the peak still on it (independent sweep)."""
    target = 25.0
    lin = rj.design_for_resonance(target, paper1, free=FREE)
    kw = dict(n_lanes=9, horizon_cycles=50.0)
    base = rj.refine_simulated_peak(lin, steps=3, **kw)
    up = rj.refine_simulated_peak(lin, steps=6, objective="spin", spin_weight=0.2, **kw)
    assert up.report["violated_constraints"] == []
    _independent_constraint_check(up.body, lin.constraints, lin.free)
    assert abs(up.peak_hz - target) / target < 1e-3
    grid = np.linspace(0.96, 1.04, 9) * target
    v_up = rj.verification_sweep(up.body, grid, t1=4.0)
    v_base = rj.verification_sweep(base.body, grid, t1=4.0)
    assert abs(v_up.peak_hz - target) <= v_up.grid_step_hz + 1e-9
    assert np.nanmax(v_up.spin) > 1.5 * np.nanmax(v_base.spin), (np.nanmax(v_up.spin), np.nanmax(v_base.spin))
