r"""Animations and film strips of a rattleback from an `AttitudeSolution` (matplotlib).

The body is drawn as the paper's semi-ellipsoid: the lower half of the ellipsoid (the
rolling hull, Lambert-shaded) closed by a flat deck, with a red marker stripe along
$+b_1$ so the heading can be read. The platform is a grey square at height 0 with the
round hole that `footprint_radius` sizes (dashed) and the contact path drawn as it grows.

The scene is drawn in the coordinates $(X, -Y, \text{up})$, which show the platform
as seen from above with the inertial $\hat x_1$ to the right: the inertial frame of
`simulate_attitude` has $\hat z_1$ pointing down, so $(\hat x_1, -\hat y_1, \hat u)$ is
its right-handed upward version. Lengths on the plots are in mm.

Effects only: nothing here is traced or differentiated. Figures are made outside pyplot
(`matplotlib.figure.Figure` on an Agg canvas), so a user's backend, current figure and open
windows are left as they were.
"""

from __future__ import annotations

import os
import shutil

import numpy as np

from ._attitude import AttitudeSolution, footprint_radius
from ._body import Rattleback

_LIGHT = np.array([-0.4, -0.5, 0.77])
_LIGHT = _LIGHT / np.linalg.norm(_LIGHT)
_HULL = np.array([0.83, 0.62, 0.30])  # wood
_DECK = np.array([0.93, 0.80, 0.55])
_STRIPE = np.array([0.80, 0.08, 0.08])


def frame_times(t0: float, t1: float, fps: float, slowdown: float = 1.0) -> np.ndarray:
    r"""Simulation times of the frames of a video at `fps` frames/s, slowed by `slowdown`.

    One video second shows $1/$`slowdown` simulated seconds (`slowdown=1`: real time;
    `2`: half speed; `0.5`: twice as fast).

    **Arguments:**

    - `t0`, `t1`: simulated interval (s).
    - `fps`: frames per second of the video (Hz), > 0.
    - `slowdown`: > 0.

    **Returns:**

    The frame times (s), from `t0` in steps of $1/(\text{fps}\cdot\text{slowdown})$ up to `t1`.

    **Raises:**

    `ValueError` for non-positive `fps`/`slowdown` or `t1 <= t0`.
    """
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be > 0 (frames per second, Hz), got {fps!r}")
    if not (np.isfinite(slowdown) and slowdown > 0):
        raise ValueError(f"slowdown must be > 0 (1 = real time, 2 = half speed), got {slowdown!r}")
    if not (np.isfinite(t0) and np.isfinite(t1) and t1 > t0):
        raise ValueError(f"need t1 > t0, got t0={t0!r}, t1={t1!r}")
    dt = 1.0 / (fps * slowdown)
    n = int(np.floor((t1 - t0) / dt * (1 + 1e-12))) + 1
    return t0 + dt * np.arange(n)


def _frame_indices(ts: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Nearest save index for each frame time, refusing solutions saved too coarsely."""
    if len(times) > 1:
        spacing = np.max(np.diff(ts))
        if spacing > np.min(np.diff(times)) * (1 + 1e-9):
            raise ValueError(
                f"the solution is saved every {spacing:.4g} s, more coarsely than the frames "
                f"({np.min(np.diff(times)):.4g} s apart): save more densely (n_save) or use fewer frames"
            )
    idx = np.clip(np.searchsorted(ts, times), 0, len(ts) - 1)
    prev = np.clip(idx - 1, 0, len(ts) - 1)
    take_prev = np.abs(ts[prev] - times) < np.abs(ts[idx] - times)
    return np.where(take_prev, prev, idx)


class _Scene:
    """Precomputed geometry of one run, drawn frame by frame into a 3D axis."""

    def __init__(self, sol: AttitudeSolution, body: Rattleback, n_phi: int = 36, n_eta: int = 9):
        self.ts = np.asarray(sol.ts)
        self.R = np.asarray(sol.attitude)  # (n, 3, 3), inertial (x1, y1, z1 down) = R body
        self.com_xy = np.asarray(sol.com_xy)
        self.contact = np.asarray(sol.contact_xy(body))
        self.height = np.asarray(sol.com_height(body))
        self.spin = np.asarray(sol.spin)
        self.heading = np.asarray(sol.heading)
        a = np.asarray(body.semi_axes)
        self.h = float(body.com_offset)
        self.a = a
        phi = np.linspace(0, 2 * np.pi, n_phi + 1)
        eta = np.linspace(0, np.pi / 2, n_eta)
        E, P = np.meshgrid(eta, phi, indexing="ij")
        # hull: lower half (b3 points down), ellipsoid centre at -h b3 from the COM
        self.hull = np.stack([a[0] * np.sin(E) * np.cos(P), a[1] * np.sin(E) * np.sin(P), a[2] * np.cos(E) - self.h])
        self.hull_n = np.stack(
            [np.sin(E) * np.cos(P) / a[0], np.sin(E) * np.sin(P) / a[1], np.cos(E) / a[2]]
        )  # outward normal (unnormalised)
        rho = np.linspace(0, 1, 4)
        Rr, P2 = np.meshgrid(rho, phi, indexing="ij")
        self.deck = np.stack([a[0] * Rr * np.cos(P2), a[1] * Rr * np.sin(P2), -self.h + 0 * Rr])
        self.hull_stripe = self._stripe_mask(self.hull)
        self.deck_stripe = self._stripe_mask(self.deck)
        self.radius = footprint_radius(sol, body, self.contact[0])
        self.centre = self.contact[0]

    def _stripe_mask(self, pts):
        # face centres: average of the four corners
        c = 0.25 * (pts[:, :-1, :-1] + pts[:, 1:, :-1] + pts[:, :-1, 1:] + pts[:, 1:, 1:])
        return (np.abs(c[1]) < 0.22 * self.a[1]) & (c[0] > 0.15 * self.a[0])

    def _to_plot(self, i, pts):
        """Body points (3, ...) relative to the COM -> plot coordinates (X, -Y, up) in mm."""
        R = self.R[i]
        q = np.tensordot(R, pts, axes=(1, 0))  # inertial (x1, y1, z1 down)
        x = q[0] + self.com_xy[i, 0] - self.centre[0]
        y = q[1] + self.com_xy[i, 1] - self.centre[1]
        up = -q[2] + self.height[i]
        return 1e3 * x, -1e3 * y, 1e3 * up

    def _colors(self, i, normals, base, stripe_mask):
        R = self.R[i]
        n = np.tensordot(R, normals, axes=(1, 0))
        n = np.stack([n[0], -n[1], -n[2]])  # to plot axes
        n = n / np.linalg.norm(n, axis=0, keepdims=True)
        nc = 0.25 * (n[:, :-1, :-1] + n[:, 1:, :-1] + n[:, :-1, 1:] + n[:, 1:, 1:])
        lam = np.clip(np.tensordot(_LIGHT, nc, axes=(0, 0)), 0, 1)
        shade = 0.35 + 0.65 * lam
        col = np.where(stripe_mask[..., None], _STRIPE, base) * shade[..., None]
        rgba = np.concatenate([np.clip(col, 0, 1), np.ones(col.shape[:-1] + (1,))], -1)
        # plot_surface wants facecolors shaped like the grid; the last row/col is unused
        out = np.ones(normals.shape[1:] + (4,))
        out[:-1, :-1] = rgba
        return out

    def setup_axes(self, ax, elev=28.0, azim=-60.0):
        L = 1e3 * max(self.radius * 1.08, 1.2 * self.a[0])
        zt = 0.6 * L
        ax.set_xlim(-L, L)
        ax.set_ylim(-L, L)
        ax.set_zlim(0, zt)
        ax.set_box_aspect((1, 1, zt / L), zoom=1.45)
        ax.view_init(elev=elev, azim=azim)
        ax.set_proj_type("ortho")  # no perspective distortion of the long, flat body
        ax.set_axis_off()
        # draw in a fixed order (platform, path, hull, deck) instead of mplot3d's
        # per-collection depth sort, which puts the large platform in front of the body
        ax.computed_zorder = False
        self.L = L

    def draw(self, ax, i, *, show_text=True, path=True):
        """Draw frame `i` (a save index) and return the artists."""
        arts = []
        L = self.L
        xs = np.array([[-L, L], [-L, L]])
        ys = np.array([[-L, -L], [L, L]])
        arts.append(ax.plot_surface(xs, ys, np.zeros_like(xs), color=(0.82, 0.84, 0.86), shade=False, zorder=0))
        th = np.linspace(0, 2 * np.pi, 121)
        rr = 1e3 * self.radius
        arts += ax.plot(rr * np.cos(th), rr * np.sin(th), 0 * th, "--", color="0.35", lw=0.8, zorder=1)
        if path and i > 0:
            cx = 1e3 * (self.contact[: i + 1, 0] - self.centre[0])
            cy = -1e3 * (self.contact[: i + 1, 1] - self.centre[1])
            arts += ax.plot(cx, cy, 0 * cx, color="tab:blue", lw=0.9, zorder=1)
        X, Y, Z = self._to_plot(i, self.hull)
        arts.append(
            ax.plot_surface(
                X,
                Y,
                Z,
                facecolors=self._colors(i, self.hull_n, _HULL, self.hull_stripe),
                shade=False,
                linewidth=0,
                zorder=2,
            )
        )
        deck_n = np.zeros_like(self.deck)
        deck_n[2] = -1.0  # deck faces up (b3 points down)
        X, Y, Z = self._to_plot(i, self.deck)
        arts.append(
            ax.plot_surface(
                X, Y, Z, facecolors=self._colors(i, deck_n, _DECK, self.deck_stripe), shade=False, linewidth=0, zorder=3
            )
        )
        if show_text:
            arts.append(
                ax.text2D(
                    0.02,
                    0.95,
                    f"t = {self.ts[i]:5.2f} s   spin n = {self.spin[i]:+6.2f} rad/s",
                    transform=ax.transAxes,
                    fontsize=8,
                )
            )
        return arts


def _new_figure(**kwargs):
    """A figure on its own Agg canvas, outside pyplot: the user's backend, current figure and
    open windows are left alone, and the figure is freed with its last reference."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from mpl_toolkits.mplot3d import Axes3D  # noqa: F401  (registers the "3d" projection)

    fig = Figure(**kwargs)
    FigureCanvasAgg(fig)
    return fig


def _check_common(sol, body, dpi, size):
    if not isinstance(sol, AttitudeSolution):
        raise TypeError(f"sol must be an AttitudeSolution (from simulate_attitude), got {type(sol).__name__}")
    if not isinstance(body, Rattleback):
        raise TypeError(f"body must be a Rattleback, got {type(body).__name__}")
    if not (isinstance(dpi, (int, float)) and dpi > 0):
        raise ValueError(f"dpi must be > 0, got {dpi!r}")
    if len(size) != 2 or not all(s > 0 for s in size):
        raise ValueError(f"size must be two positive numbers (inches), got {size!r}")


def animate(
    sol: AttitudeSolution,
    body: Rattleback,
    path: str,
    *,
    fps: float = 20.0,
    slowdown: float = 1.0,
    n_frames: int | None = None,
    dpi: float = 60,
    size: tuple[float, float] = (4.0, 3.2),
    elev: float = 28.0,
    azim: float = -60.0,
    title: str | None = None,
) -> dict:
    r"""Write a 3D animation of a run as a GIF (Pillow) or MP4 (ffmpeg).

    Frames are picked from the saved points of `sol` (nearest save time), so solve
    densely (e.g. several save points per frame: the contact path uses them all) and
    let this decimate.

    **Arguments:**

    - `sol`: an `AttitudeSolution` from `simulate_attitude`.
    - `body`: its `Rattleback`.
    - `path`: output file, ending in `.gif` or `.mp4` (MP4 needs `ffmpeg` on PATH).
    - `fps`: frames per second of the video (Hz).
    - `slowdown`: 1 for real time, 2 for half speed, ... (see `frame_times`).
    - `n_frames`: if given, exactly this many frames evenly spread over the run
        (overrides `slowdown`; `fps` is then only the playback rate).
    - `dpi`, `size`: resolution and figure size in inches (keep them small for GIFs).
    - `elev`, `azim`: camera angles (degrees).
    - `title`: optional title.

    **Returns:**

    A dict with `path`, `n_frames`, `frame_times` (s) and `video_duration` (s).

    **Raises:**

    - `ValueError` for a bad suffix, missing ffmpeg for MP4, bad `fps`/`slowdown`/
        `n_frames`, or a solution saved more coarsely than the frames.
    - `TypeError` if `sol` or `body` have the wrong type.
    """
    from matplotlib import animation

    _check_common(sol, body, dpi, size)
    ext = os.path.splitext(path)[1].lower()
    if ext not in (".gif", ".mp4"):
        raise ValueError(f"path must end in .gif or .mp4, got {path!r}")
    if ext == ".mp4" and shutil.which("ffmpeg") is None:
        raise ValueError("writing .mp4 needs ffmpeg on PATH, which is not installed; use a .gif path")
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be > 0 (Hz), got {fps!r}")
    ts = np.asarray(sol.ts)
    if n_frames is not None:
        if not (isinstance(n_frames, (int, np.integer)) and 1 <= n_frames <= len(ts)):
            raise ValueError(f"n_frames must be an int in [1, {len(ts)}] (the number of save points), got {n_frames!r}")
        times = np.linspace(ts[0], ts[-1], int(n_frames))
    else:
        times = frame_times(float(ts[0]), float(ts[-1]), fps, slowdown)
    idx = _frame_indices(ts, times)
    scene = _Scene(sol, body)
    fig = _new_figure(figsize=size, dpi=dpi)
    ax = fig.add_axes([0, 0, 1, 0.93 if title else 1], projection="3d")
    scene.setup_axes(ax, elev, azim)
    if title:
        fig.suptitle(title, fontsize=9)
    state = {"arts": []}

    def update(k):
        for a in state["arts"]:
            a.remove()
        state["arts"] = scene.draw(ax, int(idx[k]))
        return state["arts"]

    anim = animation.FuncAnimation(fig, update, frames=len(idx), blit=False)
    writer = animation.PillowWriter(fps=fps) if ext == ".gif" else animation.FFMpegWriter(fps=fps)
    anim.save(path, writer=writer, dpi=dpi)
    return {
        "path": path,
        "n_frames": len(idx),
        "frame_times": ts[idx],
        "video_duration": len(idx) / fps,
    }


def film_strip(
    sol: AttitudeSolution,
    body: Rattleback,
    path: str,
    *,
    n_panels: int = 6,
    times: np.ndarray | None = None,
    ncols: int = 4,
    dpi: float = 110,
    panel_size: float = 2.2,
    elev: float = 28.0,
    azim: float = -60.0,
    title: str | None = None,
) -> dict:
    r"""Write a static multi-panel "film strip" of a run (PNG/PDF/SVG) for papers.

    `n_panels` 3D snapshots (evenly spaced, or at `times`), followed by one top-view
    panel with the contact path, the centre-of-mass path and the bounding circle of the
    body (`footprint_radius`) about the initial contact point.

    **Arguments:**

    - `sol`, `body`: as for `animate`.
    - `path`: output image file (any matplotlib format, e.g. `.png`).
    - `n_panels`: number of snapshots (>= 1) when `times` is not given.
    - `times`: snapshot times (s) inside the run.
    - `ncols`: panels per row.
    - `dpi`, `panel_size`: resolution and panel size (inches).
    - `elev`, `azim`: camera angles (degrees).
    - `title`: optional figure title.

    **Returns:**

    A dict with `path`, `times` (s, the snapshot times used) and `footprint_radius` (m).

    **Raises:**

    `ValueError` for bad `n_panels`, `ncols` or `times`; `TypeError` as for `animate`.
    """
    _check_common(sol, body, dpi, (panel_size, panel_size))
    ts = np.asarray(sol.ts)
    if times is None:
        if not (isinstance(n_panels, (int, np.integer)) and n_panels >= 1):
            raise ValueError(f"n_panels must be an int >= 1, got {n_panels!r}")
        times = np.linspace(ts[0], ts[-1], int(n_panels))
    times = np.asarray(times, dtype=np.float64)
    if times.ndim != 1 or times.size == 0 or np.any(times < ts[0] - 1e-12) or np.any(times > ts[-1] + 1e-12):
        raise ValueError(f"times must be a non-empty 1-D array inside [{ts[0]}, {ts[-1]}] s")
    if not (isinstance(ncols, (int, np.integer)) and ncols >= 1):
        raise ValueError(f"ncols must be an int >= 1, got {ncols!r}")
    idx = np.argmin(np.abs(ts[None, :] - times[:, None]), axis=1)
    scene = _Scene(sol, body)
    n = len(idx) + 1
    nrows = int(np.ceil(n / ncols))
    fig = _new_figure(figsize=(panel_size * min(ncols, n), panel_size * 0.85 * nrows), dpi=dpi)
    for k, i in enumerate(idx):
        ax = fig.add_subplot(nrows, min(ncols, n), k + 1, projection="3d")
        scene.setup_axes(ax, elev, azim)
        scene.draw(ax, int(i), show_text=False)
        ax.set_title(f"t = {ts[i]:.2f} s, n = {scene.spin[i]:+.1f} rad/s", fontsize=7)
    ax = fig.add_subplot(nrows, min(ncols, n), n)
    c = scene.centre
    ax.plot(1e3 * (scene.contact[:, 0] - c[0]), 1e3 * (scene.contact[:, 1] - c[1]), lw=0.7, label="contact point")
    ax.plot(1e3 * (scene.com_xy[:, 0] - c[0]), 1e3 * (scene.com_xy[:, 1] - c[1]), lw=0.7, label="centre of mass")
    th = np.linspace(0, 2 * np.pi, 200)
    ax.plot(1e3 * scene.radius * np.cos(th), 1e3 * scene.radius * np.sin(th), "k--", lw=0.7, label="body bound")
    ax.set_aspect("equal")
    ax.invert_yaxis()  # the inertial z1 points down: seen from above, +y1 is down the page
    ax.set_xlabel("x1 (mm)", fontsize=7)
    ax.set_ylabel("y1 (mm), seen from above", fontsize=7)
    ax.tick_params(labelsize=6)
    ax.legend(fontsize=5, loc="upper right")
    ax.set_title(f"ground track, bound {1e3 * scene.radius:.1f} mm", fontsize=7)
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    return {"path": path, "times": ts[idx], "footprint_radius": scene.radius}
