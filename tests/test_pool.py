"""Local worker processes (`rattlejax._batch.pool`): the sweep's default on a multi-core CPU."""

import operator
import os

import numpy as np
import pytest

import rattlejax as rj
from rattlejax._batch import pool as _pool
from rattlejax._batch import runner as _runner

FREQS = np.linspace(6.0, 30.0, 8)
KW = dict(t1=0.2, method="rk4", chunk_size=2, progress=False)


def _same(a, b):
    a, b = a.copy(), b.copy()
    for ds in (a, b):  # provenance: where and when it ran
        ds.attrs.pop("computed_with")
        ds.attrs.pop("history")
    assert a.identical(b), [k for k in a.data_vars if not a[k].identical(b[k])]


@pytest.fixture
def two_workers(monkeypatch):
    monkeypatch.setenv("RATTLEJAX_WORKERS", "2")
    yield
    _pool.shutdown()


def test_auto_sweep_on_worker_processes_equals_local(paper1, two_workers):
    """Four chunks: run by two single-device worker processes, bit for bit the local result."""
    local = rj.sweep(paper1, FREQS, executor=None, **KW)
    assert '"executor": "local"' in local.attrs["computed_with"]
    ds = rj.sweep(paper1, FREQS, **KW)  # executor="auto"
    assert "WorkerPool" in ds.attrs["computed_with"] and '"workers": 2' in ds.attrs["computed_with"]
    _same(ds, local)
    # one chunk, or explicit devices: this process
    assert _runner.choose_executor("auto", 2, 2) is None
    assert _runner.choose_executor("auto", 8, 2, devices=1) is None
    assert isinstance(_runner.choose_executor("auto", 8, 2), _pool.WorkerPool)


def test_a_small_batch_does_not_start_the_pool_where_start_work_is_set(monkeypatch, two_workers):
    """With `start_work` set (the command line's one-batch processes), a batch below it stays
    here unless the pool is already running; the library's default (0) starts it."""
    assert _pool.start_work == 0.0 and not _pool.running()
    assert isinstance(_runner.choose_executor("auto", 8, 2, work=1.0), _pool.WorkerPool)
    _pool.shutdown()
    monkeypatch.setattr(_pool, "start_work", 1e7)
    assert _runner.choose_executor("auto", 8, 2, work=1e6) is None
    assert not _pool.running()  # nothing was started
    assert isinstance(_runner.choose_executor("auto", 8, 2, work=2e7), _pool.WorkerPool)
    assert _pool.running()
    assert isinstance(_runner.choose_executor("auto", 8, 2, work=1e6), _pool.WorkerPool)  # running: used
    assert isinstance(_runner.choose_executor("auto", 8, 2, work=None), _pool.WorkerPool)


def test_no_pool_when_turned_off(monkeypatch):
    monkeypatch.setenv("RATTLEJAX_WORKERS", "1")
    assert _runner.choose_executor("auto", 10_000, 256) is None
    monkeypatch.setenv("RATTLEJAX_WORKERS", "two")
    with pytest.raises(ValueError, match="RATTLEJAX_WORKERS must be an integer >= 0.*'two'"):
        _runner.choose_executor("auto", 10_000, 256)
    with pytest.raises(ValueError, match="executor must be 'auto', None or"):
        _runner.choose_executor("fast", 10_000, 256)


def test_worker_errors_are_reported_and_a_dead_worker_is_replaced():
    pool = _pool.WorkerPool(1, _pool._worker_env())
    try:
        assert pool.submit(operator.add, 2, 3).result(timeout=120) == 5
        with pytest.raises(ValueError, match="invalid literal"):
            pool.submit(int, "x").result(timeout=60)  # an exception in the task comes back as itself
        with pytest.raises(_pool.WorkerDied, match="exited \\(code 3\\)"):
            pool.submit(os._exit, 3).result(timeout=60)
        assert pool.submit(os.getpid).result(timeout=120) != os.getpid()  # a new worker took over
        if hasattr(os, "sched_getaffinity"):
            assert len(pool.submit(os.sched_getaffinity, 0).result(timeout=60)) == 1  # pinned to one core
    finally:
        pool.close()
    with pytest.raises(RuntimeError, match="shut down"):
        pool.submit(operator.add, 1, 1)
