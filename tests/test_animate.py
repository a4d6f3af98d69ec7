"""Animation, film strip and the `rattlejax animate` CLI (rattlejax/_animate.py, rattlejax/cli/_animate.py)."""

import shutil

import jax.numpy as jnp
import numpy as np
import pytest
from PIL import Image

import rattlejax as rj
from rattlejax.cli import main


@pytest.fixture(scope="module")
def short_run(paper1):
    """0.5 s of the paper's reversal, saved every 5 ms."""
    model = rj.Model(paper1, rj.Sinusoid(0.0, 19.0))
    return rj.simulate_attitude(model, rj.upright_state(omega=(0.0, 0.0, -5.0)), 0.5, ts=jnp.linspace(0.0, 0.5, 101))


def _gif_frames(path):
    with Image.open(path) as im:
        return im.n_frames


def test_frame_times():
    t = rj.frame_times(0.0, 1.0, fps=10.0, slowdown=2.0)  # 1 s at half speed: 2 s of video
    np.testing.assert_allclose(t, np.arange(21) * 0.05, atol=1e-15)
    assert len(rj.frame_times(0.0, 1.0, fps=20.0)) == 21  # real time
    assert len(rj.frame_times(0.0, 1.0, fps=20.0, slowdown=0.5)) == 11  # double speed
    with pytest.raises(ValueError, match="slowdown"):
        rj.frame_times(0.0, 1.0, fps=20.0, slowdown=0.0)
    with pytest.raises(ValueError, match="fps"):
        rj.frame_times(0.0, 1.0, fps=-1.0)


def test_animate_writes_requested_frames(short_run, paper1, tmp_path):
    out = rj.animate(short_run, paper1, str(tmp_path / "a.gif"), n_frames=5, dpi=25, size=(2.0, 1.6))
    assert out["n_frames"] == 5
    assert _gif_frames(tmp_path / "a.gif") == 5
    np.testing.assert_allclose(out["frame_times"], np.linspace(0, 0.5, 5), atol=1e-12)


def test_animate_slowdown_frame_count(short_run, paper1, tmp_path):
    # 0.5 s at 10 fps slowed 2x: 1 s of video, frames 0.05 s of simulation apart
    out = rj.animate(short_run, paper1, str(tmp_path / "b.gif"), fps=10.0, slowdown=2.0, dpi=25, size=(2.0, 1.6))
    assert out["n_frames"] == 11
    assert _gif_frames(tmp_path / "b.gif") == 11
    assert out["video_duration"] == pytest.approx(1.1)
    np.testing.assert_allclose(np.diff(out["frame_times"]), 0.05, atol=1e-12)


def test_animate_refuses_bad_input(short_run, paper1, tmp_path):
    with pytest.raises(ValueError, match="coarsely"):  # frames 2.5 ms apart, saves 5 ms apart
        rj.animate(short_run, paper1, str(tmp_path / "c.gif"), fps=40.0, slowdown=10.0)
    with pytest.raises(ValueError, match=".gif or .mp4"):
        rj.animate(short_run, paper1, str(tmp_path / "c.avi"), n_frames=2)
    with pytest.raises(ValueError, match="n_frames"):
        rj.animate(short_run, paper1, str(tmp_path / "c.gif"), n_frames=0)
    with pytest.raises(TypeError, match="AttitudeSolution"):
        rj.animate(rj.simulate(rj.Model(paper1), rj.upright_state(), 0.1, n_save=3), paper1, str(tmp_path / "c.gif"))
    if shutil.which("ffmpeg") is None:
        with pytest.raises(ValueError, match="ffmpeg"):
            rj.animate(short_run, paper1, str(tmp_path / "c.mp4"), n_frames=2)


def test_film_strip(short_run, paper1, tmp_path):
    out = rj.film_strip(short_run, paper1, str(tmp_path / "s.png"), n_panels=3, dpi=30, panel_size=1.5)
    np.testing.assert_allclose(out["times"], [0.0, 0.25, 0.5], atol=1e-12)
    assert out["footprint_radius"] == pytest.approx(rj.footprint_radius(short_run, paper1))
    with Image.open(tmp_path / "s.png") as im:
        w, h = im.size
    # 3 snapshots + the ground-track panel on one row of 4 panels of 1.5 in at 30 dpi
    assert w == pytest.approx(4 * 1.5 * 30, abs=2) and h == pytest.approx(0.85 * 1.5 * 30, abs=2)
    with pytest.raises(ValueError, match="times"):
        rj.film_strip(short_run, paper1, str(tmp_path / "t.png"), times=[0.1, 2.0])


def test_user_backend_and_figures_untouched(short_run, paper1, tmp_path):
    """`animate` and `film_strip` draw outside pyplot: a user's backend, open figures and
    current figure are the same afterwards (no `matplotlib.use`, no `plt.close`)."""
    import matplotlib
    import matplotlib.pyplot as plt

    before = matplotlib.get_backend()
    plt.switch_backend("svg")  # a non-Agg backend a user might have chosen
    try:
        mine = plt.figure()
        fignums = plt.get_fignums()
        rj.animate(short_run, paper1, str(tmp_path / "u.gif"), n_frames=2, dpi=20, size=(1.5, 1.2))
        rj.film_strip(short_run, paper1, str(tmp_path / "u.png"), n_panels=1, dpi=20, panel_size=1.5)
        assert matplotlib.get_backend().lower() == "svg"
        assert plt.get_fignums() == fignums
        assert plt.gcf() is mine
        plt.close(mine)
    finally:
        plt.switch_backend(before)


def test_cli_animate(tmp_path, capsys):
    import json

    gif, png = tmp_path / "r.gif", tmp_path / "r.png"
    rc = main(
        [
            "animate",
            "--spin",
            "-5",
            "--accel",
            "0",
            "--t1",
            "0.3",
            "--fps",
            "10",
            "--dpi",
            "20",
            "--size",
            "2,1.6",
            "--out",
            str(gif),
            "--film-strip",
            str(png),
            "--panels",
            "2",
            "--json",
        ]
    )
    assert rc == 0
    assert _gif_frames(gif) == 4
    assert png.stat().st_size > 0
    captured = capsys.readouterr()
    rep = json.loads(captured.out)  # --json: stdout is the ground-track report only
    assert rep["footprint_radius"] >= 0.047  # paper-I's a1
    assert str(gif) in captured.err  # progress lines go to stderr


@pytest.mark.parametrize(
    "argv, msg",
    [
        (["--accel", "20"], "below g"),  # the rolling model would lift off
        (["--t1", "100", "--fps", "20"], "max-frames"),
        (["--out", "x.avi"], ".gif or .mp4"),
        (["--tilt", "0.1"], "--tilt"),
    ],
)
def test_cli_animate_errors(argv, msg, capsys):
    assert main(["animate", *argv]) == 2
    assert msg in capsys.readouterr().err


def test_drawn_body_touches_platform_at_contact_point(short_run, paper1):
    """The rendered hull's lowest point is on the platform (height 0) at the contact point
    of the ground track: the drawing places the body where the physics does. Checked on a
    run of paper-I and on tilted states of a body with a centre-of-mass offset."""
    import diffrax
    from conftest import random_body

    from rattlejax._animate import _Scene

    body = random_body(np.random.default_rng(11))
    assert abs(float(body.com_offset)) > 1e-4
    zs = jnp.stack(
        [
            rj.attitude_state(rj.upright_state(tilt=t), body, heading=1.3, contact=(0.002, -0.001))
            for t in ((0.0, 0.0), (0.15, -0.1), (-0.2, 0.25))
        ]
    )
    tilted = rj.AttitudeSolution(jnp.arange(3.0), zs, {}, diffrax.RESULTS.successful)
    for sol, b, frames in ((short_run, paper1, range(0, 101, 10)), (tilted, body, range(3))):
        sc = _Scene(sol, b, n_phi=720, n_eta=181)
        contact = 1e3 * (np.asarray(sol.contact_xy(b)) - sc.centre)
        for i in frames:
            X, Y, Z = sc._to_plot(i, sc.hull)  # mm, relative to the initial contact point
            k = np.unravel_index(np.argmin(Z), Z.shape)
            assert -1e-9 < Z[k] < 1e-3  # on the platform, up to the mesh's sag (mm)
            assert np.hypot(X[k] - contact[i, 0], Y[k] + contact[i, 1]) < 0.5  # mm; plot y is -Y
