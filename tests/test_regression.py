"""Outputs recorded before the engine was unified (`tests/record_regression.py`), pinned.

Every feature that runs a trajectory is covered; a change of numerics anywhere in the
integration path, the lane runner or a feature's read-out shows up here.
"""

import json
import pathlib

import numpy as np
import pytest
from record_regression import cases

RECORDED = json.loads((pathlib.Path(__file__).parent / "data" / "regression.json").read_text())

# Adaptive-path diagnostics and window means are sampled at `stats_rate_hz` samples per
# second now, on a grid that no longer depends on the sweep's highest frequency: they are
# recorded from the old grid, so they are compared to the sampling error of that grid.
RESAMPLED = {
    "sweep_adaptive_peak_w1",
    "sweep_adaptive_peak_w2",
    "sweep_adaptive_min_normal_force",
    "sweep_batch_drag_spin",
}


@pytest.fixture(scope="module")
def now():
    return cases()


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(RECORDED))
def test_output_unchanged(now, name):
    want = np.asarray(RECORDED[name], dtype=np.float64)
    got = np.asarray(now[name], dtype=np.float64)
    assert got.shape == want.shape, name
    if name in RESAMPLED:  # old grid: 8 samples per period of the top frequency
        np.testing.assert_allclose(got, want, rtol=2e-2, err_msg=name)
        assert not np.array_equal(got, want)  # resampled, as the comment above says
        return
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-13, err_msg=name)
