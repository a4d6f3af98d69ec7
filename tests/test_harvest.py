"""The rattleback harvester: energy bookkeeping, power limits, load search, maps, bad input."""

import jax
import numpy as np
import pytest

import rattlejax as rj

LOADS = np.array([0.0, 1e-7, 1e-6, 1e-3])  # N m s: none, moderate, near-optimal, "infinite"


@pytest.fixture(scope="module")
def run(paper1):
    """One vmapped 4-lane run at 19 Hz, 3 m/s^2, with the paper's (cgs) drag besides the load."""
    return rj.harvest(paper1, rj.Sinusoid(3.0, 19.0), load=LOADS, t1=4.0, t_avg=2.0, drag=rj.paper_drag("cgs"))


def test_energy_bookkeeping_closes(run):
    assert np.all(np.asarray(run.ok))
    win = np.asarray(run.work_injected)
    res = np.asarray(run.bookkeeping_residual)
    # W_inj = W_diss + dE to solver tolerance (rtol 1e-8): relative residual << 1e-8
    assert np.all(np.abs(res) <= 1e-8 * (np.abs(win) + np.asarray(run.work_dissipated)))
    # the other dissipation (drag) absorbs >= 0; the load's share is a part of the total
    other = np.asarray(run.work_dissipated) - np.asarray(run.work_load)
    assert np.all(other > 0)
    # something non-trivial happened: the platform did work and energy changed
    assert np.all(win > 1e-7)


def test_load_work_matches_trajectory(paper1, run):
    """Independent path: integrate c_e n(t)^2 from a plain `simulate` trajectory (trapezoid)."""
    m = rj.Model(paper1, rj.Sinusoid(3.0, 19.0), rj.Dissipations((rj.paper_drag("cgs"), rj.SpinLoad(LOADS[2]))))
    sol = rj.simulate(m, rj.upright_state(), 4.0, n_save=8001, rtol=1e-10, atol=1e-12)
    n2 = np.asarray(sol.spin) ** 2
    t = np.asarray(sol.ts)
    w_traj = LOADS[2] * np.trapezoid(n2, t)
    assert float(run.work_load[2]) == pytest.approx(w_traj, rel=2e-4)
    half = t >= 2.0
    p_traj = LOADS[2] * np.trapezoid(n2[half], t[half]) / 2.0
    assert float(run.power[2]) == pytest.approx(p_traj, rel=2e-4)
    assert float(run.final_spin[2]) == pytest.approx(float(sol.spin[-1]), abs=1e-5)


def test_power_zero_at_zero_and_infinite_load(run):
    p = np.asarray(run.power)
    assert p[0] == 0.0  # no load, no power (exactly)
    assert float(run.mean_spin[0]) > 5.0  # ... although the body spins fast
    assert p[1] > 1e-7 and p[2] > 1e-7  # microwatts in between
    assert p[3] < 0.01 * p[2]  # a very stiff load blocks the spin
    assert float(run.mean_spin[3]) < 0.02 * float(run.mean_spin[2])


# Every call below runs 4 lanes with the paper's (cgs) drag, like the `run` fixture, so one
# compile of the batched solve serves harvest, harvested_power, optimal_load, harvest_dataset
# and the CLI (t1 = 1.5 s, window 1 s).
KW = dict(accel_amplitude=3.0, t1=1.5, t_avg=1.0, drag=rj.paper_drag("cgs"))
FREQS = np.array([15.0, 19.0, 21.0, 25.0])


@pytest.fixture(scope="module")
def batch_power(paper1):
    return np.asarray(rj.harvested_power(paper1, FREQS, load=1e-7, **KW))


def test_harvested_power_batches_and_vmaps(paper1, batch_power):
    p = batch_power
    assert p.shape == (4,) and np.all(np.isfinite(p)) and np.all(p > 0)
    # resonance shows: 19 Hz (near the spin-up peak) beats 15 and 25 Hz by far
    assert p[1] > 3 * max(p[0], p[3])
    # same numbers through jax.vmap of the scalar call (traced frequencies)
    pv = np.asarray(jax.vmap(lambda f: rj.harvested_power(paper1, f, load=1e-7, **KW))(FREQS))
    np.testing.assert_allclose(pv, p, rtol=1e-10)
    # load fraction scales the delivered power linearly; broadcasting frequency x fraction
    pf = np.asarray(rj.harvested_power(paper1, 19.0, load=1e-7, load_fraction=np.array([0.25, 0.5, 0.75, 1.0]), **KW))
    np.testing.assert_allclose(pf, np.array([0.25, 0.5, 0.75, 1.0]) * p[1], rtol=1e-12)


def test_coil_load():
    ce, phi = rj.coil_load(0.01, np.array([0.0, 10.0, 30.0]), 10.0)
    np.testing.assert_allclose(ce, 1e-4 / np.array([10.0, 20.0, 40.0]))
    np.testing.assert_allclose(phi, [0.0, 0.5, 0.75])
    with pytest.raises(ValueError, match="motor_constant"):
        rj.coil_load(0.0, 1.0, 1.0)


def test_optimal_load_and_dataset(paper1, batch_power):
    opt = rj.optimal_load(paper1, 19.0, bounds=(1e-8, 1e-4), n_grid=4, n_refine=1, **KW)
    assert opt.loads.size == 8 and np.all(np.diff(opt.loads) > 0)
    assert opt.power == np.nanmax(opt.powers) and opt.power > 0
    assert 1e-8 < opt.load < 1e-4
    # the refined grid lies between the neighbours of the first round's best
    first = np.geomspace(1e-8, 1e-4, 4)
    in_first = np.isclose(opt.loads[:, None], first[None, :], rtol=1e-12).any(axis=1)
    assert in_first.sum() == 4
    kbest = int(np.argmax(opt.powers[in_first]))
    refined = opt.loads[~in_first]
    assert np.all((refined > first[max(kbest - 1, 0)]) & (refined < first[min(kbest + 1, 3)]))
    # the best load beats the 1e-7 N m s of batch_power at 19 Hz
    assert opt.power >= batch_power[1] * (1 - 1e-9)
    ds = rj.harvest_dataset(
        paper1, [15.0, 21.0], [3.0], [1e-7, 1e-6], t1=1.5, t_avg=1.0, chunk_size=64, drag=KW["drag"]
    )
    assert ds["power"].dims == ("freq", "accel_amplitude", "load")
    assert not bool(ds["failed"].any()) and bool((ds["status"] == 0).all())
    assert ds["freq"].attrs["units"] == "Hz"
    # dataset lanes agree with the direct batched call
    np.testing.assert_allclose(ds["power"].sel(load=1e-7).squeeze().values, batch_power[[0, 2]], rtol=1e-9)
    assert ds["power"].attrs["units"] == "W"


def test_cli_harvest_map_and_optimum(tmp_path, capsys):
    from rattlejax.cli import main

    nc, png = tmp_path / "map.nc", tmp_path / "map.png"
    rc = main(
        [
            "harvest",
            "--freq",
            "15,21",
            "--accel",
            "3",
            "--load",
            "1e-7,1e-6",
            "--t1",
            "1.5",
            "--t-avg",
            "1",
            "--drag",
            "cgs",
            "--out",
            str(nc),
            "--plot",
            str(png),
        ]
    )
    out = capsys.readouterr().out
    assert rc == 0
    assert nc.stat().st_size > 0 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    import xarray as xr

    with xr.open_dataset(nc) as ds:
        p = ds["power"].values.squeeze()
    assert p.shape == (2, 2) and np.all(p > 0)
    # the printed table carries the same powers (uW)
    rows = [ln.split() for ln in out.splitlines() if ln.strip().startswith(("15", "21"))]
    assert len(rows) == 4
    np.testing.assert_allclose([float(r[3]) for r in rows], p.ravel() * 1e6, rtol=1e-3)
    # without --load: the optimum search prints the best load and its power
    rc = main(
        [
            "harvest",
            "--freq",
            "19",
            "--accel",
            "3",
            "--t1",
            "1.5",
            "--t-avg",
            "1",
            "--load-bounds",
            "1e-8,1e-4",
            "--n-grid",
            "4",
            "--n-refine",
            "0",
            "--drag",
            "cgs",
        ]
    )
    out = capsys.readouterr().out
    assert rc == 0
    line = next(ln for ln in out.splitlines() if ln.startswith("optimal load"))
    load, uw = float(line.split()[4]), float(line.split()[-2])
    opt = rj.optimal_load(rj.PRESETS["paper-I"], 19.0, bounds=(1e-8, 1e-4), n_grid=4, n_refine=0, **KW)
    assert load == pytest.approx(opt.load, rel=1e-2) and uw == pytest.approx(opt.power * 1e6, rel=1e-2)


@pytest.mark.parametrize(
    "argv, name",
    [
        (["--load=-1e-7"], "load"),
        (["--freq", "abc", "--load", "1e-7"], "--freq"),
        (["--t1", "2", "--t-avg", "3", "--load", "1e-7"], "t_avg"),
        (["--load-bounds", "1e-6"], "--load-bounds"),
        (["--freq", "17,19"], "--load"),
        (["--accel", "12", "--load", "1e-7"], "accel_amplitude"),
    ],
)
def test_cli_harvest_bad_input(argv, name, capsys):
    from rattlejax.cli import main

    assert main(["harvest", "--t1", "1.5", "--t-avg", "1", *argv]) == 2
    assert name in capsys.readouterr().err


def test_bad_input(paper1):
    kw = dict(accel_amplitude=3.0, t1=2.0, t_avg=1.0)
    with pytest.raises(ValueError, match="load"):
        rj.harvested_power(paper1, 19.0, load=-1e-7, **kw)
    with pytest.raises(ValueError, match="t_avg"):
        rj.harvested_power(paper1, 19.0, load=1e-7, accel_amplitude=3.0, t1=2.0, t_avg=3.0)
    with pytest.raises(ValueError, match="load_fraction"):
        rj.harvested_power(paper1, 19.0, load=1e-7, load_fraction=1.5, **kw)
    with pytest.raises(ValueError, match="freq_hz"):
        rj.harvested_power(paper1, -1.0, load=1e-7, **kw)
    with pytest.raises(ValueError, match="below g"):
        rj.harvested_power(paper1, 19.0, load=1e-7, accel_amplitude=12.0, t1=2.0, t_avg=1.0)
    with pytest.raises(ValueError, match="bounds"):
        rj.optimal_load(paper1, 19.0, bounds=(1e-6, 1e-8), **kw)
