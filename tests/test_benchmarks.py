"""The benchmark tools: the numba anchor is the same model, and `benchmarks/run.py` runs.

No timing is asserted here; `make bench` is where speed is measured.
"""

import importlib
import importlib.util
import json
import pathlib
import sys

import numpy as np
import pytest

BENCH = pathlib.Path(__file__).resolve().parents[1] / "benchmarks"


def _load(name):
    """A module of benchmarks/ (`run` is loaded under a name of its own)."""
    if str(BENCH) not in sys.path:
        sys.path.insert(0, str(BENCH))
    if name != "run":
        return importlib.import_module(name)
    key = "rattlejax_benchmarks_run"
    if key not in sys.modules:
        spec = importlib.util.spec_from_file_location(key, BENCH / "run.py")
        sys.modules[key] = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(sys.modules[key])
    return sys.modules[key]


def test_numba_rhs_equals_vector_field():
    """The anchor's hand-flattened right-hand side is `rattlejax.vector_field` to round-off on
    random bodies (tilted inertia, centre-of-mass offset), states, times and excitations."""
    pytest.importorskip("numba")
    nb = _load("numba_baseline")
    assert nb.check_rhs(n_cases=100, seed=1) < 1e-13


@pytest.mark.slow
def test_numba_kernel_integrates_to_the_scipy_solution():
    """The anchor's fixed-step DOP853 loop (about 20 s of numba compilation) reaches the spin of a
    tight scipy DOP853 solve, and its error falls at high order with the step."""
    pytest.importorskip("numba")
    import rattlejax as rj

    nb = _load("numba_baseline")
    sc = _load("scipy_baseline")
    body = rj.PRESETS["paper-I"]
    f, t1 = np.array([3.0, 19.0, 31.0]), 0.5
    want = np.array(
        [
            sc.scipy_lane(body, fi, rtol=1e-12, atol=1e-14, t1=t1, y0=rj.upright_state(), dtmax_periods=None)[0]
            for fi in f
        ]
    )
    err = [np.max(np.abs(nb.sweep_spin(body, f, steps_per_period=spp, t1=t1)[0] - want)) for spp in (8, 16)]
    assert err[1] < 2e-9
    assert err[0] / err[1] > 100  # 8th order: about 2^8 from halving the step (a 5th-order slip gives 32)


def test_frontier_picks_the_fastest_config_at_or_below_each_band():
    run = _load("run")
    rows = [
        dict(tool="rattlejax", method="a", setting="1", lanes_per_s=100.0, max_err=5e-5, failed=0),
        dict(tool="rattlejax", method="b", setting="2", lanes_per_s=50.0, max_err=5e-7, failed=0),
        dict(tool="rattlejax", method="c", setting="3", lanes_per_s=80.0, max_err=2e-7, failed=1),  # a failed lane
        dict(tool="numba", method="x", setting="1", lanes_per_s=200.0, max_err=2e-4, failed=0),  # not <= 1e-4
        dict(tool="numba", method="x", setting="2", lanes_per_s=150.0, max_err=9e-5, failed=0),
        dict(tool="numba", method="x", setting="3", lanes_per_s=90.0, max_err=1e-7, failed=0),
        dict(tool="rattlejax", method="d", setting="4", error="ValueError: no such method"),
    ]
    fr = run.frontier(rows, bands=(1e-4, 1e-6, 1e-8))
    assert [e["band"] for e in fr] == [1e-4, 1e-6, 1e-8]
    assert fr[0]["rattlejax"]["method"] == "a" and fr[0]["numba"]["setting"] == "2"
    assert fr[0]["ratio_rattlejax_numba"] == pytest.approx(100 / 150)
    assert fr[1]["rattlejax"]["method"] == "b" and fr[1]["ratio_rattlejax_numba"] == pytest.approx(50 / 90)
    assert fr[2]["rattlejax"] is None and fr[2]["numba"] is None and fr[2]["ratio_rattlejax_numba"] is None
    assert fr[0]["scipy"] is None


def test_quick_run_writes_the_frontier(tmp_path):
    """`benchmarks/run.py --quick` end to end on 4 lanes (one compiled sweep program, scipy on one lane)."""
    run = _load("run")
    R = run.main(["--quick", "--lanes", "4", "--methods", "dopri8", "--no-numba", "--out", str(tmp_path)])
    saved = json.loads((tmp_path / "results.json").read_text())
    md = (tmp_path / "results.md").read_text()
    assert saved["machine"]["cores"] >= 1 and saved["machine"]["cpu_model"]
    assert [e["band"] for e in saved["frontier"]] == list(run.BANDS)
    for band in ("1e-04", "1e-06", "1e-08"):
        assert f"| {band} |" in md
    rows = {(r["tool"], r["method"]): r for r in R["rows"]}
    assert set(rows) == {("rattlejax", "default"), ("rattlejax", "dopri8"), ("scipy", "DOP853 adaptive")}
    # rtol 1e-8 against the rtol 1e-12 reference on the same lanes: small, and not zero
    for key in [("rattlejax", "default"), ("rattlejax", "dopri8"), ("scipy", "DOP853 adaptive")]:
        r = rows[key]
        assert 0 < r["max_err"] < 1e-6, key
        assert r["lanes_per_s"] > 0 and r["failed"] == 0
    assert rows[("rattlejax", "dopri8")]["lanes"] == 4 and rows[("scipy", "DOP853 adaptive")]["lanes"] == 1
    assert saved["frontier"][1]["rattlejax"]["tool"] == "rattlejax"
    assert saved["frontier"][1]["paired"] is None  # nothing to pair with without the numba anchor


@pytest.mark.slow
def test_quick_run_with_the_numba_anchor(tmp_path):
    """The same smoke run with the numba anchor: timed before and after rattlejax, in the frontier."""
    pytest.importorskip("numba")
    run = _load("run")
    R = run.main(["--quick", "--lanes", "4", "--methods", "dopri8", "--no-scipy", "--out", str(tmp_path)])
    nb = [r for r in R["rows"] if r["tool"] == "numba"]
    assert len(nb) == 1 and len(nb[0]["pass_lanes_per_s"]) == 2 and nb[0]["lanes"] == 4
    assert 0 < nb[0]["max_err"] < 1e-5  # 8 steps per period against the rtol 1e-12 reference
    assert R["numba"]["rhs_max_rel_diff"] < 1e-13 and R["numba"]["threads"] >= 1
    assert R["frontier"][0]["numba"] is not None and R["frontier"][0]["ratio_rattlejax_numba"] > 0
    p = R["frontier"][0]["paired"]  # re-timed alternately: one run of each in a quick run
    assert len(p["rattlejax_runs_s"]) == len(p["numba_runs_s"]) == 1 and p["ratio_rattlejax_numba"] > 0
    assert "numba anchor:" in (tmp_path / "results.md").read_text()


@pytest.mark.slow
def test_startup_benchmark_runs(tmp_path):
    """`benchmarks/startup.py --quick`: a first run from an empty cache and a repeat, both
    successful, recorded with the machine (no timing is checked)."""
    st = _load("startup")
    out = tmp_path / "startup.json"
    assert st.main(["--quick", "--out", str(out)]) == 0
    R = json.loads(out.read_text())
    assert R["machine"]["cores"] >= 1 and R["machine"]["cpu_model"]
    rows = {r["command"]: r for r in R["rows"]}
    assert set(rows) == {label for label, _ in st.QUICK}
    for r in rows.values():
        assert r["exit_status"] == [0], r
        assert len(r["first_wall_s"]) == 1 and len(r["repeated_wall_s"]) == 1
