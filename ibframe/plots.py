"""Figures made for the user: velocity profiles and run snapshots. Axes in physical units."""
from __future__ import annotations

from pathlib import Path

import numpy as np


def pyplot():
    """matplotlib's ``pyplot`` on the non-interactive Agg backend (the figures are written to
    files; no display is needed). Where Agg cannot be set (a GUI event loop already running) the
    current backend is kept. Imported on first use, so importing ibframe does not import
    matplotlib."""
    import matplotlib
    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    return plt


def plot_profile(y, ux, exact, path, title="", error=None) -> Path:
    """x-velocity profile across the channel: numerical points against the analytic curve.

    y [m], ux [m/s] (x-averaged), exact [m/s] or None. Written as PNG to ``path``.
    """
    plt = pyplot()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(5.5, 4.0), dpi=120)
    y_um = np.asarray(y) * 1e6
    if exact is not None:
        ax.plot(np.asarray(exact) * 1e3, y_um, "-", color="0.3", lw=1.5, label="analytic")
    ax.plot(np.asarray(ux) * 1e3, y_um, "o", ms=3.5, mfc="none", color="C0", label="ibframe")
    ax.set_xlabel("u_x [mm/s]")
    ax.set_ylabel("y [µm]")
    if error is not None:
        title = f"{title}\nrelative L2 error {error:.2e}"
    ax.set_title(title, fontsize=9)
    ax.legend(frameon=False)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def _frame_image(ax, f, i, field="speed"):
    """Draw frame i of an open h5py File: the flow speed (or u_x) with cell outlines on top."""
    x = f["grid/x"][...] * 1e6
    y = f["grid/y"][...] * 1e6
    h = (x[1] - x[0]) if len(x) > 1 else 1.0
    u = f["frames/velocity"][i]
    img = np.hypot(u[0], u[1]) if field == "speed" else u[0]
    im = ax.imshow(img * 1e3, origin="lower", cmap="viridis", aspect="equal",
                   extent=(x[0] - h / 2, x[-1] + h / 2, y[0] - h / 2, y[-1] + h / 2))
    if "markers" in f and i < f["markers/X"].shape[0]:
        X = f["markers/X"][i] * 1e6
        off = f["cells/offsets"][...]
        kinds = [k.decode() for k in f["cells/kind"][...]]
        L = x[-1] + h / 2 - (x[0] - h / 2)
        for c in range(len(off) - 1):
            P = X[off[c]:off[c + 1]]
            d = np.diff(P[:, 0])
            d -= L * np.floor(d / L + 0.5)
            P = P.copy()
            P[1:, 0] = P[0, 0] + np.cumsum(d)
            P = np.vstack([P, P[:1]])
            col = "white" if kinds[c] == "rbc" else "red"
            for shift in (-L, 0.0, L):
                ax.plot(P[:, 0] + shift, P[:, 1], "-", color=col, lw=0.8)
        ax.set_xlim(x[0] - h / 2, x[-1] + h / 2)
        ax.set_ylim(y[0] - h / 2, y[-1] + h / 2)
    ax.set_xlabel("x [µm]")
    ax.set_ylabel("y [µm]")
    ax.set_title(f"t = {f['frames/time'][i] * 1e3:.4g} ms", fontsize=9)
    return im


def plot_run(h5_path, out_dir=None, times=None, gif: bool = False, field="speed",
             fps: int = 8) -> list:
    """Figures of a run: PNG snapshots of the flow with cell outlines at the frames nearest to
    ``times`` [s] (default: first, middle, last), and optionally a GIF of all frames.

    Returns the list of written paths."""
    import h5py
    plt = pyplot()
    h5_path = Path(h5_path)
    out_dir = Path(out_dir) if out_dir else h5_path.parent
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    with h5py.File(h5_path, "r") as f:
        t = f["frames/time"][...]
        nf = len(t)
        if times is None:
            idx = sorted({0, nf // 2, nf - 1})
        else:
            idx = sorted({int(np.argmin(np.abs(t - s))) for s in times})
        label = "speed [mm/s]" if field == "speed" else "u_x [mm/s]"
        for i in idx:
            fig, ax = plt.subplots(figsize=(7, 4), dpi=120)
            im = _frame_image(ax, f, i, field)
            fig.colorbar(im, ax=ax, label=label, shrink=0.8)
            fig.tight_layout()
            p = out_dir / f"{h5_path.stem}_frame{i:04d}.png"
            fig.savefig(p)
            plt.close(fig)
            written.append(p)
        if gif:
            from matplotlib.animation import FuncAnimation, PillowWriter
            fig, ax = plt.subplots(figsize=(7, 4), dpi=90)

            def draw(i):
                ax.clear()
                _frame_image(ax, f, i, field)

            anim = FuncAnimation(fig, draw, frames=nf)
            p = out_dir / f"{h5_path.stem}.gif"
            anim.save(p, writer=PillowWriter(fps=fps))
            plt.close(fig)
            written.append(p)
    return written
