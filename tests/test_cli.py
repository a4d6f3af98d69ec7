"""The command line: `simulate` and `demo` (what `make run` runs), end to end on tiny runs."""

import numpy as np
import pytest
import xarray as xr

from rattlejax._cli import main


def test_simulate_writes_series_and_records_amplitude(tmp_path, capsys):
    stem = tmp_path / "run"
    f = 19.0
    rc = main(["simulate", "--displacement", str(2.0 / (2 * np.pi * f) ** 2), "--freq", str(f), "--t1", "0.3",
               "--n-save", "31", "--out", str(stem)])
    assert rc == 0
    out = capsys.readouterr().out
    assert "spin at t1" in out and "lift-off: no" in out
    ds = xr.open_dataset(stem.with_suffix(".nc"), engine="h5netcdf")
    assert ds.attrs["accel_amplitude_m_s2"] == pytest.approx(2.0)
    assert ds.sizes["t"] == 31 and ds["spin"].attrs["units"] == "rad/s"
    csv = np.loadtxt(stem.with_suffix(".csv"), delimiter=",", skiprows=1)
    np.testing.assert_allclose(csv[:, 0], ds["t"].values)
    assert stem.with_suffix(".png").stat().st_size > 1000


@pytest.mark.parametrize(
    "argv, match",
    [
        (["simulate", "--accel", "12"], "below g"),
        (["simulate", "--tilt", "0.1"], "--tilt"),
        (["simulate", "--preset", "nope"], "valid presets"),
        (["simulate", "--semi-axes", "0.04,-0.01,0.009"], "semi_axes"),
    ],
)
def test_simulate_bad_input(argv, match, capsys):
    assert main(argv) == 2
    assert match in capsys.readouterr().err


def test_demo_smoke(tmp_path, capsys):
    rc = main(["demo", "--out", str(tmp_path), "--n-freq", "3", "--fmin", "10", "--fmax", "19", "--t1", "1"])
    assert rc == 0
    out = capsys.readouterr().out
    assert "spin reversal" in out and "resonance scan (3 frequencies" in out
    for name in ("reversal.png", "resonance.png", "resonance.csv", "reversal.csv", "reversal.nc"):
        assert (tmp_path / name).stat().st_size > 0
    spin = np.loadtxt(tmp_path / "resonance.csv", delimiter=",", skiprows=1)[:, 1]
    assert spin[-1] > spin[0]  # 19 Hz spins up faster than 10 Hz, already within 1 s
