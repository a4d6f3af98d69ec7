import os

os.environ.setdefault("MPLBACKEND", "Agg")
# No test writes compiled programs into the user's cache folder; the tests that check the
# cache name their own folder (RATTLEJAX_CACHE_DIR, or rattlejax._batch.cache.use).
os.environ["RATTLEJAX_CACHE_DIR"] = "off"
# Sweeps run in this process unless a test asks for worker processes (tests/test_pool.py):
# a pool per test process would recompile every program in every worker.
os.environ.setdefault("RATTLEJAX_WORKERS", "1")

import jax

jax.config.update("jax_enable_x64", True)
# One JAX device in this process, as the tests were written for (rattlejax would ask for one per
# core); the tests of several devices start their own processes, which keep rattlejax's default.
jax.config.update("jax_num_cpu_devices", 1)

import pytest

import rattlejax as rj


def _memory_maps() -> int:
    try:
        with open("/proc/self/maps") as f:
            return sum(1 for _ in f)
    except OSError:  # not Linux
        return 0


@pytest.fixture(autouse=True, scope="module")
def _bounded_memory_maps():
    """Drop JAX's compiled programs after a test module when this process holds many memory
    mappings: each compiled CPU program maps its code, and a whole suite of programs in one
    process can reach the kernel's limit (vm.max_map_count, 65530 by default), where the
    compiler's next mmap fails and the process crashes. Modules that share session fixtures
    keep them (only the compiled code goes, and recompiles on demand)."""
    yield
    if _memory_maps() > 30_000:
        import gc

        jax.clear_caches()
        gc.collect()


@pytest.fixture(scope="session")
def paper1():
    return rj.PRESETS["paper-I"]


@pytest.fixture
def rng():
    """A freshly seeded generator per test: a test's draws do not depend on which tests ran before."""
    import numpy as np

    return np.random.default_rng(20261213)


def random_body(rng, with_offset=True):
    """A random valid solid-ellipsoid rattleback with stable upright rest."""
    import numpy as np

    a1 = rng.uniform(0.02, 0.08)
    a2 = rng.uniform(0.3, 0.6) * a1
    a3 = rng.uniform(0.6, 0.95) * a2
    h = rng.uniform(-0.3, 0.3) * a3 if with_offset else 0.0
    # Keep upright rest stable: centre-of-mass height a3 - h below 0.9 x the smaller radius of curvature.
    h = max(h, a3 - 0.9 * a2**2 / a3) if with_offset else h
    delta = rng.uniform(0.05, 0.5)
    mass = rng.uniform(1e-4, 1e-1)
    return rj.Rattleback.solid_ellipsoid(mass, np.array([a1, a2, a3]), delta, h)
