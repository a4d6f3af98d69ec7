"""The disk cache of compiled programs (`rattlejax._batch.cache`) beside JAX's persistent cache.

What goes wrong only shows across processes: an executable that XLA:CPU loaded from JAX's
persistent cache serialises without its kernels, and an entry written from it fails when a
later process runs it. Each stage below is a fresh interpreter.
"""

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from rattlejax._batch import cache as _cache

_STAGE = textwrap.dedent(
    """
    import contextlib, json, os, sys
    root, programs, mode = sys.argv[1], sys.argv[2], sys.argv[3]
    import jax, jax.numpy as jnp
    jax.config.update("jax_enable_x64", True)
    jax.config.update("jax_compilation_cache_dir", os.path.join(root, "xla"))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)
    from rattlejax._batch import cache as _cache

    if mode == "as-before":  # the cache as it was: compiled through JAX's persistent cache
        _cache._without_persistent_cache = contextlib.nullcontext
    compiled = []
    if mode == "load-only":
        def no_compiling(self, leaves, treedef):
            raise AssertionError("compiled instead of loading")
        _cache.DiskCached._compile = no_compiling

    def f(x, n):
        return jax.lax.fori_loop(0, n, lambda i, y: jnp.sin(y) * 1.1 + jnp.cos(y[::-1]), x)

    _cache.use(os.path.join(root, programs))
    x = jnp.linspace(0.0, 1.0, 64)
    out = _cache.DiskCached(f, "test-program", "f")(x, 10)
    ref = jax.jit(f, static_argnums=1)(x, 10)
    assert len(jax.local_devices()) == int(os.environ["JAX_NUM_CPU_DEVICES"])
    print(json.dumps({"out": [float(v) for v in out], "ref": [float(v) for v in ref],
                      "entries": sorted(os.listdir(_cache.folder()))}))
    """
)


def _stage(tmp_path, programs, mode="plain", devices=1):
    script = tmp_path / "stage.py"
    script.write_text(_STAGE)
    env = {**os.environ, "JAX_PLATFORMS": "cpu", "TF_CPP_MIN_LOG_LEVEL": "3", "JAX_NUM_CPU_DEVICES": str(devices)}
    r = subprocess.run(
        [sys.executable, str(script), str(tmp_path), programs, mode],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    res = json.loads(r.stdout.strip().splitlines()[-1])
    assert res["out"] == res["ref"]  # bit for bit
    return res


@pytest.mark.slow
def test_an_entry_written_while_jax_cache_holds_the_program_runs_later(tmp_path):
    """A fresh program folder beside a JAX cache that already holds the program (a source
    edit, a pruned folder): the entry written then runs in the next process, and the chunk
    program does not go into JAX's cache at all."""
    _stage(tmp_path, "first")  # compiles; the small eager programs go into JAX's cache
    _stage(tmp_path, "second")  # the same program, its entry written anew
    res = _stage(tmp_path, "second", "load-only")
    assert len(res["entries"]) == 1 and res["entries"][0].endswith(".jaxexe")
    assert not [n for n in os.listdir(tmp_path / "xla") if n.startswith("jit_program")]


@pytest.mark.slow
def test_an_entry_that_loads_but_fails_to_run_is_a_miss(tmp_path):
    """An entry written the old way (through JAX's cache) loads but cannot run: the next
    process compiles afresh, gives the right numbers without an error, and replaces it."""
    _stage(tmp_path, "warm", "as-before")  # puts the program into JAX's cache
    before = _stage(tmp_path, "broken", "as-before")  # loaded from JAX's cache, then written
    name = before["entries"][0]
    broken = (tmp_path / "broken" / name).read_bytes()
    after = _stage(tmp_path, "broken")  # runs, recompiles, rewrites
    assert after["entries"] == [name]
    assert (tmp_path / "broken" / name).read_bytes() != broken
    _stage(tmp_path, "broken", "load-only")


def test_programs_with_custom_calls_run_but_are_not_written(tmp_path, monkeypatch):
    """LAPACK calls and Python callbacks do not survive serialisation on XLA:CPU (a LAPACK
    program loaded again crashed the process): such a program runs, compiled once, and
    nothing is written; a plain program beside it is written."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from rattlejax._batch import cache as _cache

    monkeypatch.setenv("RATTLEJAX_CACHE_DIR", str(tmp_path))
    assert _cache.folder() == str(tmp_path / "programs")

    def lapack(a):
        return jnp.sort_complex(jnp.linalg.eigvals(a))

    def callback(x):
        return jax.pure_callback(np.cos, jax.ShapeDtypeStruct(x.shape, x.dtype), x) + 1.0

    a = jnp.asarray([[2.0, 1.0], [0.5, 3.0]])
    for fn, arg in ((lapack, a), (callback, a[0])):
        cached = _cache.DiskCached(fn, fn.__name__, fn.__name__)
        np.testing.assert_allclose(cached(arg), jax.jit(fn)(arg), rtol=1e-15)
        np.testing.assert_allclose(cached(arg), jax.jit(fn)(arg), rtol=1e-15)  # the kept program
        assert not (tmp_path / "programs").exists() or not os.listdir(tmp_path / "programs")
    plain = _cache.DiskCached(lambda x: jnp.sin(x) * 2, "plain", "plain")
    np.testing.assert_allclose(plain(a), jnp.sin(a) * 2)
    assert [n.startswith("plain-") for n in os.listdir(tmp_path / "programs")] == [True]


@pytest.mark.slow
def test_a_one_device_program_loads_in_a_process_with_several_devices(tmp_path):
    """An entry runs on the devices it was compiled for: a one-device program loaded again
    where JAX has two CPU devices once expected two shards of every argument, failed its
    first run, and was compiled again on every run."""
    _stage(tmp_path, "two", devices=2)
    res = _stage(tmp_path, "two", "load-only", devices=2)
    assert len(res["entries"]) == 1


def test_the_key_changes_with_each_version_the_device_kind_and_count(monkeypatch):
    """A compiled program is keyed by everything that could make it stale: an upgrade of any one
    package that compiles or defines it, another device kind, another device count."""
    import importlib.metadata as md

    import jax

    from rattlejax._batch import cache as _cache

    real_version, real_devices = md.version, jax.devices()

    class FakeDevice:
        def __init__(self, i, kind):
            self.id, self.device_kind, self.client = i, kind, real_devices[0].client

    def key(bump=None, devices=None):
        monkeypatch.setattr(md, "version", lambda p: real_version(p) + (".post1" if p == bump else ""))
        monkeypatch.setattr(jax, "devices", lambda *a: real_devices if devices is None else devices)
        _cache._environment_digest.cache_clear()
        return _cache._environment_digest()

    try:
        base = key()
        assert key() == base  # deterministic
        keys = {"base": base}
        for p in ("rattlejax", "jax", "jaxlib", "equinox", "diffrax"):
            keys[p] = key(bump=p)
        kind = real_devices[0].device_kind
        keys["device kind"] = key(devices=[FakeDevice(0, kind + " (other)")])
        keys["device count"] = key(devices=[FakeDevice(i, kind) for i in range(len(real_devices) + 1)])
        if len(real_devices) == 1:
            assert key(devices=[FakeDevice(real_devices[0].id, kind)]) == base  # the fake stands in faithfully
        assert len(set(keys.values())) == len(keys), keys
    finally:
        monkeypatch.undo()
        _cache._environment_digest.cache_clear()


_SCRIPT = textwrap.dedent(
    """
    import json, os, sys
    import numpy as np
    import rattlejax as rj
    from rattlejax._batch import cache as _cache

    if sys.argv[1] == "load-only":
        def no_compiling(self, leaves, treedef):
            raise AssertionError("compiled instead of loading")
        _cache.DiskCached._compile = no_compiling
    ds = rj.sweep(rj.PRESETS["paper-I"], np.linspace(0.5, 38, int(sys.argv[2])), t1=1.0, progress=False,
                  chunk_size=int(sys.argv[3]))
    print(json.dumps({"spin": ds.spin.values.tolist(), "folder": _cache.folder()}))
    """
)


def _script(tmp_path, mode, lanes, chunk, workers):
    script = tmp_path / "script.py"
    script.write_text(_SCRIPT)
    env = {
        **{k: v for k, v in os.environ.items() if k != "TF_CPP_MIN_LOG_LEVEL"},  # XLA's own logs on
        "RATTLEJAX_CACHE_DIR": str(tmp_path / "cache"),
        "RATTLEJAX_WORKERS": str(workers),
    }
    r = subprocess.run(
        [sys.executable, str(script), mode, str(lanes), str(chunk)],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    # loading a program prints nothing: no XLA:CPU tuning-feature line (main process or workers)
    assert not _cache._TUNING_FEATURE_LOG.search(r.stderr), r.stderr[-3000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_loading_drops_only_the_tuning_feature_lines(capfd):
    """What XLA:CPU writes on descriptor 2 while a program loads passes through the filter,
    except its line about a tuning flag (+prefer-no-gather / +prefer-no-scatter); a real
    missing instruction-set feature still shows."""
    tuning = (
        "E1220 00:35:37.592490 23290 cpu_aot_loader.cc:195] Loading XLA:CPU AOT result. Target machine "
        "feature +prefer-no-gather is not  supported on the host machine. Machine type used ...\n"
    )
    real = tuning.replace("+prefer-no-gather", "+avx512f")
    other = "W0000 some other warning\n"
    with _cache._without_tuning_feature_log():
        os.write(2, (tuning + other + tuning.replace("gather", "scatter") + real).encode())
    err = capfd.readouterr().err
    assert err == other + real


@pytest.mark.slow
def test_a_library_script_loads_its_programs_when_run_again(tmp_path):
    """A plain script (no command line) keeps its compiled programs by default: the second
    run of the same script, in a fresh process, loads them (compiling made to fail) and its
    numbers are bit-identical; with two worker processes the workers load them too (no new
    entry is written)."""
    first = _script(tmp_path, "plain", 8, 256, 1)
    assert first["folder"] == str(tmp_path / "cache" / "programs")
    entries = sorted(os.listdir(tmp_path / "cache" / "programs"))
    assert any(e.startswith("_lane-") for e in entries), entries
    second = _script(tmp_path, "load-only", 8, 256, 1)
    assert second["spin"] == first["spin"]
    # two chunks on two local worker processes: each compiles into the same folder once ...
    pool_first = _script(tmp_path, "plain", 8, 4, 2)
    pool_entries = sorted(os.listdir(tmp_path / "cache" / "programs"))
    assert len(pool_entries) > len(entries), (entries, pool_entries)  # the workers wrote their 4-lane program
    # ... and a rerun finds them all
    pool_second = _script(tmp_path, "plain", 8, 4, 2)
    assert sorted(os.listdir(tmp_path / "cache" / "programs")) == pool_entries
    assert pool_second["spin"] == pool_first["spin"]
    np.testing.assert_allclose(pool_first["spin"], first["spin"], rtol=0, atol=0)
