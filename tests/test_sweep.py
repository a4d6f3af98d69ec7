"""Tests of rattlejax.sweep: lanes vs simulate, fast path vs diffrax, padding, compile count,
multi-device, resume, failure/lift-off flags, the paper-I resonance."""

import os
import subprocess
import sys
import textwrap

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import rattlejax as rj
from rattlejax import _sweep


@pytest.fixture(autouse=True, scope="module")
def _cheap_rk4_compiles():
    """Compile rk4 without its 8-step unroll here (same code path as fixed-tsit5's 2-step
    unroll, which the diffrax cross-check covers); keeps the suite's compile time down."""
    from rattlejax import _integrate
    from rattlejax._batch import cache as _cache
    from rattlejax._batch import runner as _runner

    old = _integrate.UNROLL["rk4"]
    _integrate.UNROLL["rk4"] = 1
    _runner._jit_chunk.cache_clear()
    _cache.chunk_program.cache_clear()
    yield
    _integrate.UNROLL["rk4"] = old
    _runner._jit_chunk.cache_clear()
    _cache.chunk_program.cache_clear()


def _bodies(*bodies):
    return jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *bodies)


def test_lane_equals_simulate(paper1):
    """Every lane of a (body x freq) sweep equals a single simulate() with the same parameters."""
    other = rj.Rattleback.solid_ellipsoid(0.02, (0.06, 0.018, 0.012), 0.3, 0.001)
    bodies = _bodies(paper1, other)
    freqs = np.array([8.0, 19.0, 27.0])
    tol = dict(rtol=1e-10, atol=1e-12)
    ds = rj.sweep(bodies, freqs, t1=2.0, method="tsit5", chunk_size=2, progress=False, **tol)
    assert ds.spin.dims == ("body", "freq")
    assert not ds.failed.any()
    for i, body in enumerate((paper1, other)):
        for j, f in enumerate(freqs):
            m = rj.Model(body, rj.Sinusoid(3.0, f))
            sol = rj.simulate(m, rj.upright_state(), 2.0, n_save=2, solver=diffrax.Tsit5(), **tol)
            assert abs(float(ds.spin[i, j]) - float(sol.spin[-1])) < 1e-7
    np.testing.assert_allclose(ds.delta.values, [paper1.delta, other.delta])


@pytest.mark.parametrize("method,solver", [("fixed-tsit5", diffrax.Tsit5)])
def test_fast_path_equals_diffrax_constant_steps(paper1, method, solver):
    """The scan fast path is the same tableau as diffrax: equal to round-off at equal steps."""
    f, t1 = 19.0, 1.0
    ds = rj.sweep(paper1, [f], t1=t1, method=method, steps_per_period=6, progress=False, chunk_size=2)
    n = int(ds.num_steps[0])
    m = rj.Model(paper1, rj.Sinusoid(3.0, f))
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(rj.vector_field),
        solver(),
        0.0,
        t1,
        t1 / n,
        rj.upright_state(),
        args=m,
        stepsize_controller=diffrax.ConstantStepSize(),
        max_steps=n + 1,
    )
    assert int(sol.stats["num_steps"]) == n
    assert abs(float(ds.spin[0]) - float(rj.spin_rate(sol.ys[-1]))) < 1e-11


def test_rk4_is_fourth_order(paper1):
    ref = rj.sweep(paper1, [19.0], t1=1.0, method="fixed-tsit5", steps_per_period=80, progress=False, chunk_size=2)
    e = []
    for spp in (20, 40):
        ds = rj.sweep(paper1, [19.0], t1=1.0, method="rk4", steps_per_period=spp, progress=False, chunk_size=2)
        e.append(abs(float(ds.spin[0] - ref.spin[0])))
    assert 10 < e[0] / e[1] < 24  # 2^4 = 16


def test_diagnostics_agree_between_paths(paper1):
    """Peak rates and contact extremes: diffrax SaveAt(fn=contact_force) sampling vs the
    fast path's fused stage-1 contact force at every step (two implementations)."""
    kw = dict(t1=2.0, progress=False, chunk_size=2)
    a = rj.sweep(paper1, [12.0, 19.0], method="tsit5", stats_rate_hz=800.0, **kw)
    b = rj.sweep(paper1, [12.0, 19.0], method="fixed-tsit5", steps_per_period=60, **kw)
    for k in ("peak_w1", "peak_w2", "min_normal_force", "max_friction_demand"):
        # both are maxima over samples (40 per period vs every step): equal to sampling error
        np.testing.assert_allclose(a[k].values, b[k].values, rtol=3e-3, err_msg=k)
    # the static value: normal force ~ M (g - A) at the bottom of the platform stroke
    assert np.all(b.min_normal_force.values < float(paper1.mass) * (9.81 - 3.0) * 1.05)


def test_padding_does_not_leak_and_compiles_once(paper1, monkeypatch):
    # 7 lanes: chunks of 2 -> last chunk 1 real + 1 padding; chunks of 4 -> last 3 real + 1
    # padding (a shifted read of the padded chunk would put the padding's value on a real lane)
    freqs = np.array([6.0, 11.0, 14.0, 17.0, 23.0, 27.0, 31.0])
    kw = dict(t1=0.5, method="rk4", progress=False)
    orig = _sweep._lane
    runs = []
    # sorted in chunks of 2 and 4; unsorted reversed lanes in chunks of 2
    for chunk, fr, srt in ((2, freqs, True), (4, freqs, True), (2, freqs[::-1], False)):
        # a fresh guard per sweep: each sweep may trace (compile) its chunk program once
        monkeypatch.setattr(_sweep, "_lane", eqx.debug.assert_max_traces(orig, max_traces=1))
        runs.append(rj.sweep(paper1, fr, chunk_size=chunk, sort_lanes=srt, **kw))
    a, b, c = runs
    for k in ("spin", "num_steps", "min_normal_force", "peak_w1"):
        # equal up to the last bit a SIMD lane position can change (1 ulp)
        np.testing.assert_allclose(a[k].values, b[k].values, rtol=1e-14, atol=0)
        np.testing.assert_allclose(a[k].values, c[k].values[::-1], rtol=1e-14, atol=0)


def test_lane_results_depend_on_that_lane_only(paper1):
    """A lane swept alone (or beside other lanes) gives the same value of every variable as
    inside a wider sweep: diagnostics and window means are sampled per lane."""
    freqs = np.array([12.0, 14.5, 17.0, 19.5, 22.0, 24.0])
    kw = dict(t1=1.0, method="tsit5", window=(0.5, 1.0), progress=False)
    whole = rj.sweep(paper1, freqs, chunk_size=6, **kw)
    parts = [rj.sweep(paper1, freqs[i : i + 2], chunk_size=2, **kw) for i in (0, 2, 4)]
    for k in whole.data_vars:
        got = np.concatenate([p[k].values for p in parts])
        np.testing.assert_array_equal(got, whole[k].values, err_msg=k)


def test_recompiles_are_detected(paper1, monkeypatch):
    """The trace guard can fail: a new chunk shape is a new trace (no other test uses 2 or 4 lanes)."""
    monkeypatch.setattr(_sweep, "_lane", eqx.debug.assert_max_traces(_sweep._lane, max_traces=1))
    f = [5.0, 7.0, 9.0, 11.0]
    rj.sweep(paper1, f, t1=0.1, method="rk4", chunk_size=2, devices=1, progress=False)
    with pytest.raises(RuntimeError):
        rj.sweep(paper1, f, t1=0.1, method="rk4", chunk_size=4, devices=1, progress=False)


def test_auto_method_meets_its_tolerance(paper1):
    """The default (method="auto", tol=1e-6) against a tight adaptive reference at the paper's 10 s."""
    f = np.array([5.0, 12.0, 19.0, 30.0])
    ds = rj.sweep(paper1, f, progress=False)
    assert ds.attrs["method"] == "fixed-dopri8" and ds.attrs["requested_method"] == "auto"
    ref = rj.sweep(paper1, f, method="dopri8", rtol=1e-12, atol=1e-14, progress=False)
    err = np.max(np.abs(ds.spin.values - ref.spin.values))
    assert err < 1e-6, err
    loose = rj.sweep(paper1, f, tol=1e-3, progress=False)
    assert loose.attrs["steps_per_period"] < ds.attrs["steps_per_period"]
    # an explicit method takes tol too: its lanes are checked (and refined) against it
    rk4 = rj.sweep(paper1, f[:2], method="rk4", tol=1e-6, progress=False)
    assert bool(rk4.tol_met.all()) and float(rk4.spin_error.max()) <= 1e-6


def test_failed_lane_is_flagged_not_dropped(paper1):
    ds = rj.sweep(paper1, [5.0, 30.0], t1=1.0, method="tsit5", max_steps=750, chunk_size=2, progress=False)
    # tsit5 at rtol 1e-8 takes 680 steps at 5 Hz and 829 at 30 Hz
    assert list(ds.status.values) == [0, 1]
    assert list(ds.failed.values) == [False, True]
    assert np.isfinite(ds.spin.values[0]) and np.isnan(ds.spin.values[1])
    assert ds.num_steps.values[1] == 750


def test_lift_off_and_friction_limit_flagged(paper1):
    y_throw = np.asarray(rj.upright_state(omega=(150.0, 0.0, 0.0)))
    ds = rj.sweep(
        paper1, [10.0, 19.0], t1=0.2, y0=y_throw, friction_limit=0.05, method="rk4", chunk_size=2, progress=False
    )
    assert ds.lift_off.all() and ds.invalid.all() and (ds.min_normal_force < 0).all()
    calm = rj.sweep(paper1, [10.0, 19.0], t1=2.0, friction_limit=0.2, method="rk4", chunk_size=2, progress=False)
    assert not calm.lift_off.any()
    np.testing.assert_array_equal(calm.invalid.values, calm.max_friction_demand.values > 0.2)
    assert calm.invalid.values.tolist() == [False, True]


def test_resume_after_interruption(paper1, tmp_path, monkeypatch):
    freqs = np.linspace(5.0, 30.0, 7)
    kw = dict(t1=0.5, method="rk4", chunk_size=2, progress=False)
    full = rj.sweep(paper1, freqs, **kw)
    out = tmp_path / "s.nc"
    from rattlejax._batch import runner as _runner

    real = _runner.compute_chunk
    calls = []

    def interrupting(*a):
        if len(calls) == 2:
            raise KeyboardInterrupt
        calls.append(1)
        return real(*a)

    monkeypatch.setattr(_runner, "compute_chunk", interrupting)
    with pytest.raises(KeyboardInterrupt):
        rj.sweep(paper1, freqs, output=out, **kw)
    assert not out.exists() and len(os.listdir(str(out) + ".parts")) == 3  # manifest + 2 chunks
    calls.clear()
    monkeypatch.setattr(_runner, "compute_chunk", lambda *a: (calls.append(1), real(*a))[1])
    resumed = rj.sweep(paper1, freqs, output=out, **kw)
    assert len(calls) == 2  # 4 chunks in all, 2 were done
    assert out.exists() and not os.path.exists(str(out) + ".parts")
    for k in ("spin", "num_steps", "min_normal_force", "status"):
        np.testing.assert_array_equal(resumed[k].values, full[k].values)
    calls.clear()
    again = rj.sweep(paper1, freqs, output=out, **kw)
    assert calls == [] and np.array_equal(again.spin.values, full.spin.values)
    with pytest.raises(ValueError, match="other arguments"):
        rj.sweep(paper1, freqs, output=out, **{**kw, "t1": 0.4})


def _chunk_writes(monkeypatch):
    """Record the index of each chunk file the store writes."""
    from rattlejax._batch import store as _io

    real, writes = _io.ChunkStore._write_chunk, []

    def recording(self, c, out):
        writes.append(c)
        real(self, c, out)

    monkeypatch.setattr(_io.ChunkStore, "_write_chunk", recording)
    return writes


def test_a_completed_run_writes_only_its_final_file(paper1, tmp_path, monkeypatch):
    """Chunks are kept in memory between checkpoints: a short run that completes writes no chunk file."""
    writes = _chunk_writes(monkeypatch)
    kw = dict(t1=0.5, method="rk4", chunk_size=2, progress=False)
    ds = rj.sweep(paper1, np.linspace(5.0, 30.0, 7), output=tmp_path / "s.nc", **kw)
    assert writes == [] and (tmp_path / "s.nc").exists() and not (tmp_path / "s.nc.parts").exists()
    assert int(ds.status.count()) == 7


def test_chunks_are_written_at_each_checkpoint(paper1, tmp_path, monkeypatch):
    """With `checkpoint_s` 0 every finished chunk is on disk before the next one starts."""
    from rattlejax._batch import runner as _runner
    from rattlejax._batch import store as _io

    monkeypatch.setattr(_io.ChunkStore, "checkpoint_s", 0.0)
    writes = _chunk_writes(monkeypatch)
    out = tmp_path / "s.nc"
    real, seen = _runner.compute_chunk, []

    def looking(*a):  # the chunk files present when each chunk starts
        seen.append(sorted(f for f in os.listdir(str(out) + ".parts") if f.startswith("chunk_")))
        return real(*a)

    monkeypatch.setattr(_runner, "compute_chunk", looking)
    rj.sweep(paper1, np.linspace(5.0, 30.0, 7), output=out, t1=0.5, method="rk4", chunk_size=2, progress=False)
    assert sorted(writes) == [0, 1, 2, 3]
    assert [len(s) for s in seen] == [0, 1, 2, 3]


def test_a_failed_chunk_keeps_the_finished_ones(paper1, tmp_path, monkeypatch):
    """A chunk that raises (not an interruption) still leaves the chunks finished before it on disk."""
    from rattlejax._batch import runner as _runner

    writes = _chunk_writes(monkeypatch)
    real, calls = _runner.compute_chunk, []

    def failing(*a):
        if len(calls) == 3:
            raise RuntimeError("boom")
        calls.append(1)
        return real(*a)

    monkeypatch.setattr(_runner, "compute_chunk", failing)
    out = tmp_path / "s.nc"
    with pytest.raises(rj.LaneFailure):
        rj.sweep(paper1, np.linspace(5.0, 30.0, 7), output=out, t1=0.5, method="rk4", chunk_size=2, progress=False)
    assert len(writes) == 3 and not out.exists()
    assert len([f for f in os.listdir(str(out) + ".parts") if f.startswith("chunk_")]) == 3


def test_csv_output(paper1, tmp_path):
    p = tmp_path / "s.csv"
    rj.sweep(paper1, [10.0, 20.0], t1=0.2, method="rk4", chunk_size=2, progress=False, output=p)
    text = p.read_text().splitlines()
    assert text[0].startswith("freq [Hz],") and "spin [rad/s]" in text[0].split(",") and len(text) == 3


def test_multi_device_equals_single_device(tmp_path):
    code = textwrap.dedent(
        """
        import numpy as np, jax, rattlejax as rj
        assert len(jax.devices()) == 4
        b = rj.PRESETS["paper-I"]
        f = np.linspace(4.0, 30.0, 10)
        kw = dict(t1=0.5, method="tsit5", chunk_size=8, progress=False)
        one = rj.sweep(b, f, devices=1, **kw)
        four = rj.sweep(b, f, devices=4, **kw)
        for k in ("spin", "num_steps", "min_normal_force", "peak_w2"):
            assert np.array_equal(one[k].values, four[k].values), k
        print("OK", four.attrs["computed_with"])
        """
    )
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=4", JAX_PLATFORMS="cpu")
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "OK" in r.stdout and '"devices": 4' in r.stdout


def test_paper1_resonance_peak(paper1):
    """Paper Fig. spinresonance1 (coarse): peak in 16-21 Hz, >= 3x the spin at 10 and 30 Hz."""
    freqs = np.array([10.0, 13.0, 16.0, 17.5, 19.0, 20.5, 23.0, 26.0, 30.0])
    ds = rj.sweep(paper1, freqs, method="rk4", chunk_size=2, progress=False)
    spin = ds.spin.values
    peak = freqs[np.argmax(spin)]
    assert 16.0 <= peak <= 21.0
    assert spin.max() >= 3 * spin[0] and spin.max() >= 3 * spin[-1]
    np.testing.assert_allclose(spin[[0, 4, 8]], [2.28, 9.80, 1.27], atol=0.01)  # simulate() values


@pytest.mark.parametrize(
    "kw,match",
    [
        (dict(freqs_hz=[-1.0]), "freqs_hz"),
        (dict(freqs_hz=[[1.0]]), "freqs_hz"),
        (dict(accel_amplitude=10.0), "below g"),
        (dict(displacement_amplitude=1e-2), "below g"),
        (dict(method="euler"), "method"),
        (dict(window=(5.0, 20.0)), "window"),
        (dict(method="rk4", t1=1.0, window=(0.5, 0.5001)), "shorter than the fixed step"),
        (dict(chunk_size=0), "chunk_size"),
        (dict(friction_limit=-1.0), "friction_limit"),
        (dict(rtol=0.0), "rtol"),
        (dict(y0=np.zeros(6)), "unit"),
        # the step count is bounded before anything runs (it overflowed int64, or hung)
        (dict(t1=1.0, method="fixed-dopri8", steps_per_period=1e300), "fixed steps"),
        (dict(t1=1.0, method="fixed-dopri8", steps_per_period=1e15), "fixed steps"),
        (dict(t1=1.0, method="fixed-dopri8", dt_max=1e-300), "fixed steps"),
        (dict(freqs_hz=[17.0, 1e300]), "freqs_hz"),
        (dict(freqs_hz=[17.0, 1e300], method="dopri8"), "freqs_hz"),
        (dict(freqs_hz=[1e5], method="dopri8", t1=100.0), "adaptive step limit"),
        # the bad value, not the minimum
        (dict(freqs_hz=[np.inf, 1.0, 2.0]), r"freqs_hz must be finite, got inf"),
        (dict(g=np.inf), "g must be finite"),
        (dict(displacement_amplitude=[1e-4, 1e-4, 1e-4]), r"displacement_amplitude must be a scalar or one value"),
        (dict(devices=0), "devices"),
        (dict(output="x.txt"), "output must end in .nc"),
        (dict(output="/proc/rattlejax/x.nc"), "output"),
        (dict(tol=1e-14), "tol"),
    ],
)
def test_bad_input_raises_before_compiling(paper1, kw, match):
    kw = {"freqs_hz": [10.0, 20.0], **kw}
    with pytest.raises(ValueError, match=match):
        rj.sweep(paper1, progress=False, **kw)


@pytest.mark.parametrize(
    "kw,match",
    [
        (dict(freqs_hz="abc"), "freqs_hz"),
        (dict(t1=None), "t1"),
        (dict(t1="1"), "t1"),
        (dict(g=None), "g"),
        (dict(window="ab"), "window"),
        (dict(tol="1e-6"), "tol"),
        (dict(friction_limit="a"), "friction_limit"),
        (dict(devices="a"), "devices"),
        (dict(output=3), "output"),
    ],
)
def test_wrong_types_are_named_not_converted(paper1, kw, match):
    """Strings and None are refused with a TypeError naming the parameter (docs/errors.md),
    never converted or passed on to numpy or jax."""
    kw = {"freqs_hz": [10.0, 20.0], **kw}
    with pytest.raises(TypeError, match=match):
        rj.sweep(paper1, progress=False, **kw)


def test_sweep_under_jit_says_it_is_host_side(paper1):
    with pytest.raises(TypeError, match="host-side"):
        jax.jit(lambda f: rj.sweep(paper1, f, progress=False).spin.values)(jnp.array([18.0, 19.0]))


def test_a_missing_output_folder_is_made_before_the_run(paper1, tmp_path):
    out = tmp_path / "missing" / "deeper" / "x.csv"
    ds = rj.sweep(paper1, [18.0, 19.0], t1=0.5, output=out, progress=False)
    assert out.exists() and len(ds.freq) == 2


def test_a_batched_body_cannot_take_the_frequency_dimension(paper1):
    bodies = _bodies(paper1, paper1)
    with pytest.raises(ValueError, match="body_dim"):
        rj.sweep(bodies, [18.0], body_dim="freq", progress=False)


def test_window_average(paper1):
    ds = rj.sweep(paper1, [19.0], t1=2.0, window=(1.0, 2.0), method="rk4", chunk_size=2, progress=False)
    m = rj.Model(paper1, rj.Sinusoid(3.0, 19.0))
    sol = rj.simulate(m, rj.upright_state(), 2.0, ts=np.linspace(1.0, 2.0, 2001))
    mean = float(np.mean(sol.spin))
    assert abs(float(ds.spin[0]) - mean) < 2e-3
    assert float(ds.spin[0]) != float(ds.spin_t1[0])


def test_fastpath_empty_window_is_nan_not_zero(paper1):
    """A window holding no grid point must not report a spin of 0."""
    import jax

    m = rj.Model(paper1, rj.Sinusoid(3.0, 19.0))
    y0 = rj.upright_state()

    @jax.jit
    def win(ta, tb):
        wm = rj.WindowMean(lambda t, y, model: rj.spin_rate(y), jnp.stack([ta, tb]))
        out = rj.integrate(y0, t1=0.08, args=m, stepping=rj.Fixed(jnp.asarray(8), "rk4"), window_mean=wm)
        return out.window_mean

    assert np.isnan(float(win(jnp.asarray(0.031), jnp.asarray(0.039))))  # grid 0.00, 0.01, ..., 0.08
    full = float(win(jnp.asarray(0.0), jnp.asarray(0.08)))
    assert np.isfinite(full) and full != 0.0


def test_cli_sweep_and_plot(tmp_path, capsys):
    from rattlejax.cli import main

    out = tmp_path / "s.nc"
    common = ["--t1", "0.2", "--method", "rk4", "--chunk-size", "2", "--quiet"]
    assert main(["sweep", "--nfreq", "4", "--fmin", "10", "--fmax", "30", "--out", str(out), *common]) == 0
    assert "peak spin" in capsys.readouterr().out
    assert main(["plot", str(out)]) == 0 and (tmp_path / "s.png").stat().st_size > 1000
    out2 = tmp_path / "s2.nc"
    assert (
        main(
            [
                "sweep",
                "--nfreq",
                "3",
                "--param",
                "delta",
                "--pmin",
                "0.1",
                "--pmax",
                "0.3",
                "--nparam",
                "2",
                "--out",
                str(out2),
                *common,
            ]
        )
        == 0
    )
    import xarray as xr

    with xr.open_dataset(out2) as ds:
        assert ds.spin.dims == ("delta", "freq") and np.allclose(ds.delta.values, [0.1, 0.3])
    assert main(["plot", str(out2), "--out", str(tmp_path / "h.png")]) == 0
    assert main(["sweep", "--fmin", "-1", "--out", str(out), *common]) == 2
    assert "fmin" in capsys.readouterr().err


def test_the_progress_bar_starts_after_the_program_is_ready(paper1, capsys):
    """With progress on, the sweep says on stderr that it compiles or loads its program, then
    shows a bar that ends at every lane (its rate counts the lanes, not the compile)."""
    rj.sweep(paper1, np.linspace(5.0, 30.0, 6), t1=0.5, method="rk4", chunk_size=2, progress=True)
    err = capsys.readouterr().err
    assert err.startswith("sweep: 6 lanes in 3 chunk(s); compiling or loading the program")
    assert "6/6" in err and "lane/s" in err
