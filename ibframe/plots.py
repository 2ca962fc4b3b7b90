"""Figures made for the user: velocity profiles, run snapshots, animations and per-cell time
series (``ibframe plot``). Axes in physical units: lengths in µm, times in ms, velocities in mm/s.

A run file is read with plain h5py (layout: :mod:`ibframe.io`), opened in SWMR read mode when
it allows it, so a run still being written can be drawn; the frames used are the ones every
dataset already holds (the smallest count along the frame axis). Every problem with the input is
one :class:`~ibframe.errors.IbframeError` line starting ``plot:``, raised before anything is
written; each figure is written under a temporary name in the output folder and renamed, so a
failure never leaves half a file.
"""
from __future__ import annotations

import json
import math
import os
import re
import uuid
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import IbframeError


def pyplot():
    """matplotlib's ``pyplot`` on the non-interactive Agg backend (the figures are written to
    files; no display is needed). Where Agg cannot be set (a GUI event loop already running) the
    current backend is kept. Imported on first use, so importing ibframe does not import
    matplotlib."""
    import matplotlib
    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    return plt


# --------------------------------------------------------------------------------------------
# the channel's velocity profile (drawn by the runner at the end of a run)

def plot_profile(y, ux, exact, path, title="", error=None, *, reference_label="analytic",
                 difference_label="relative L2 error") -> Path:
    """x-velocity profile across the channel: numerical points against the analytic curve.

    y (ny,) [m], ux (ny,) [m/s] (x-averaged), exact (ny,) [m/s] or None, drawn in mm/s against
    µm. ``error`` (a number) is printed under the title after ``difference_label``;
    ``reference_label`` names the analytic curve in the legend. With cells in the channel a
    caller says what the comparison is, e.g. ``reference_label="cell-free analytic"``,
    ``difference_label="relative L2 difference from the cell-free analytic profile"``.
    Written as PNG to ``path`` (its folder is created; written whole or not at all).
    """
    plt = pyplot()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(5.5, 4.0), dpi=120)
    y_um = np.asarray(y) * 1e6
    if exact is not None:
        ax.plot(np.asarray(exact) * 1e3, y_um, "-", color="0.3", lw=1.5, label=reference_label)
    ax.plot(np.asarray(ux) * 1e3, y_um, "o", ms=3.5, mfc="none", color="C0", label="ibframe")
    ax.set_xlabel("u_x [mm/s]")
    ax.set_ylabel("y [µm]")
    if error is not None:
        title = f"{title}\n{difference_label} {error:.2e}"
    ax.set_title(title, fontsize=9)
    ax.legend(frameon=False)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    md = {"Title": title, "Description": f"curves: {reference_label}, ibframe",
          "Software": "ibframe"}
    try:
        _save_atomic(path, lambda tmp: fig.savefig(tmp, format="png", metadata=md))
    finally:
        plt.close(fig)
    return path


# --------------------------------------------------------------------------------------------
# fields

@dataclass(frozen=True)
class Field:
    """A scalar field drawn from a run: display value = SI value x ``scale``, in ``unit``."""

    label: str
    """Colour-bar label (matplotlib mathtext), without the unit."""
    unit: str
    """Display unit (the unit of --vmin / --vmax / --range)."""
    scale: float
    """Factor from the SI value to the display unit."""
    needs: str
    """The /frames dataset it is computed from: 'velocity' or 'density'."""
    diverging: bool
    """Signed about zero: diverging colour map, default range symmetric about 0."""


#: --field name -> what is drawn
FIELDS: dict[str, Field] = {
    "speed": Field(r"speed $|\mathbf{u}|$", "mm/s", 1e3, "velocity", False),
    "ux": Field(r"$u_x$", "mm/s", 1e3, "velocity", False),
    "uy": Field(r"$u_y$", "mm/s", 1e3, "velocity", True),
    "vorticity": Field(r"vorticity $\omega_z = \partial_x u_y - \partial_y u_x$", "1/s", 1.0,
                       "velocity", True),
    "density": Field(r"density deviation $\rho - \rho_0$", "kg/m³", 1.0, "density", True),
}

#: outline colour and line style of each cell kind (a dark stroke under each line keeps it
#: visible on light and dark parts of viridis and RdBu)
KIND_STYLE = {"rbc": ("white", "-"), "platelet": ("#ff3df2", "-"), "ellipse": ("#ffa200", "--")}

_FORMATS = ("png", "pdf", "svg")


def _stroke() -> list:
    """Path effects of an outline: a dark stroke under the coloured line."""
    import matplotlib.patheffects as pe
    return [pe.Stroke(linewidth=2.4, foreground="black", alpha=0.8), pe.Normal()]


def vorticity(u, hx: float, hy: float | None = None, periodic_y: bool = False) -> np.ndarray:
    """z-vorticity ``omega = d(u_y)/dx - d(u_x)/dy`` [1/s] of one frame.

    u : (2, ny, nx) velocity [m/s] on nodes spaced ``hx`` [m] in x and ``hy`` [m] (default
    ``hx``) in y. Centred differences, periodic in x; in y centred inside, and one-sided second
    order at the first and last row (periodic too with ``periodic_y``). Returns (ny, nx).
    """
    u = np.asarray(u, dtype=float)
    hy = hx if hy is None else hy
    ux, uy = u[0], u[1]
    duy_dx = (np.roll(uy, -1, axis=1) - np.roll(uy, 1, axis=1)) / (2.0 * hx)
    ny = ux.shape[0]
    if periodic_y:
        dux_dy = (np.roll(ux, -1, axis=0) - np.roll(ux, 1, axis=0)) / (2.0 * hy)
    elif ny >= 3:
        dux_dy = np.gradient(ux, hy, axis=0, edge_order=2)
    elif ny == 2:
        dux_dy = np.gradient(ux, hy, axis=0, edge_order=1)
    else:
        dux_dy = np.zeros_like(ux)
    return duy_dx - dux_dy


# --------------------------------------------------------------------------------------------
# reading a run file

_CKPT = re.compile(r"^(?P<stem>.*)_step(?P<step>\d+)\.ckpt\.h5$")


@dataclass
class RunInfo:
    """What :func:`open_run` found in a run file (SI units)."""

    path: Path
    stem: str
    """File stem, used in the names of the figures."""
    name: str
    """Scene name (root attr ``scene_name``, else the stem)."""
    solver: str
    x: np.ndarray
    """(nx,) node x [m]."""
    y: np.ndarray
    """(ny,) node y [m]."""
    t: np.ndarray
    """(nf,) frame times [s], nf = frames present in every dataset."""
    fields: tuple
    """Eulerian fields saved: a subset of ('velocity', 'density')."""
    kinds: list
    """Cell kinds, one per cell ([] without cells)."""
    offsets: np.ndarray | None
    """(nc + 1,) marker offsets of the cells."""
    periodic_y: bool
    duration: float | None
    """The scene's time.duration [s] when the file says it."""
    revision: str

    @property
    def hx(self) -> float:
        """Node spacing in x [m] (from /grid/x; from /grid/y on a one-column grid)."""
        return _spacing(self.x, self.y)

    @property
    def hy(self) -> float:
        """Node spacing in y [m] (from /grid/y; from /grid/x on a one-row grid)."""
        return _spacing(self.y, self.x)

    @property
    def extent(self) -> tuple:
        """(x0, x1, y0, y1) of the domain [µm]: the nodes are cell centres."""
        hx, hy = self.hx, self.hy
        return ((self.x[0] - hx / 2) * 1e6, (self.x[-1] + hx / 2) * 1e6,
                (self.y[0] - hy / 2) * 1e6, (self.y[-1] + hy / 2) * 1e6)


def _spacing(a, b) -> float:
    for c in (a, b):
        if len(c) > 1:
            return float(c[1] - c[0])
    return 1e-6


def _err(msg: str) -> IbframeError:
    return IbframeError("plot: " + " ".join(str(msg).split()))


def _reason(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def _h5open(path: Path):
    """Open for reading, also while a run writes the file (:func:`ibframe.io.open_for_reading`)."""
    from .io import open_for_reading
    return open_for_reading(path)


def open_run(h5_path):
    """Check that ``h5_path`` is a readable ibframe run file and open it.

    Returns (h5py.File, :class:`RunInfo`); the caller closes the file. Raises a one-line
    IbframeError for a missing path, a folder, a file that is not HDF5 or is truncated, a
    checkpoint, an HDF5 file that is not a run, and a run without frames.
    """
    import h5py
    p = Path(h5_path)
    if not p.exists():
        raise _err(f"run file {str(p)!r} does not exist (give the .h5 file a run wrote)")
    if p.is_dir():
        raise _err(f"{str(p)!r} is a folder; give the run's .h5 file (e.g. {str(p / 'NAME.h5')!r})")
    try:
        is_h5 = h5py.is_hdf5(str(p))
    except OSError as exc:
        raise _err(f"{str(p)!r} cannot be read ({_reason(exc)})") from None
    if not is_h5:
        raise _err(f"{str(p)!r} is not an HDF5 file (give the .h5 file an ibframe run wrote)")
    try:
        f = _h5open(p)
    except (OSError, RuntimeError) as exc:
        why = _reason(exc)
        if "truncated" in why:
            raise _err(f"{str(p)!r} is a truncated HDF5 file (shorter than its header says: an "
                       f"incomplete copy or a full disk?) ({why})") from None
        if "lock" in why:
            raise _err(f"{str(p)!r} is locked: another process has it open for writing "
                       f"without SWMR ({why}); plot it when that process has closed it") from None
        raise _err(f"{str(p)!r} is a damaged HDF5 file and cannot be opened ({why})") from None
    try:
        info = _inspect(f, p)
    except RuntimeError as exc:     # h5py's reading of a damaged object header or heap
        f.close()
        raise _err(f"{str(p)!r} is a damaged HDF5 file and cannot be read "
                   f"({_reason(exc)})") from None
    except BaseException:
        f.close()
        raise
    return f, info


def _inspect(f, p: Path) -> RunInfo:
    m = _CKPT.match(p.name)
    if "frames" not in f and ("solver" in f and "structures" in f or m):
        step = f.attrs.get("step")
        t = f.attrs.get("t")
        when = (f" (step {int(step)}, t = {float(t) * 1e3:.6g} ms)"
                if step is not None and t is not None else "")
        run = p.with_name((m.group("stem") if m else p.stem.split("_step")[0]) + ".h5")
        beside = f"; the run's frames are in {str(run)!r}" if run.is_file() else ""
        raise _err(f"{str(p)!r} is an ibframe checkpoint{when}, not a run's output: it holds "
                   f"no frames to draw; it continues a run with `ibframe run SCENE --restart "
                   f"{p}`{beside}")
    need = ("frames/time", "grid/x", "grid/y")
    missing = [k for k in need if k not in f]
    if missing:
        raise _err(f"{str(p)!r} is an HDF5 file but not an ibframe run output (no "
                   f"/{missing[0]}; a run file has /frames/time, /grid/x and /grid/y)")
    try:
        x = f["grid/x"][...].astype(float)
        y = f["grid/y"][...].astype(float)
        fields = tuple(k for k in ("velocity", "density") if k in f["frames"])
        counts = [f["frames/time"].shape[0]]
        ny, nx = len(y), len(x)
        want = {"velocity": (2, ny, nx), "density": (ny, nx)}
        for k in fields:
            shp = f["frames"][k].shape
            if tuple(shp[1:]) != want[k]:
                raise _err(f"{str(p)!r}: /frames/{k} has shape {tuple(shp)}, expected "
                           f"(frames, {', '.join(map(str, want[k]))}) for the {nx} x {ny} grid")
            counts.append(shp[0])
        kinds, offsets = [], None
        if "cells" in f and "markers/X" in f:
            kinds = [k.decode() if isinstance(k, bytes) else str(k) for k in f["cells/kind"][...]]
            offsets = f["cells/offsets"][...].astype(np.int64)
            counts += [f["cells"][k].shape[0] for k in f["cells"]
                       if k not in ("kind", "offsets") and hasattr(f["cells"][k], "shape")]
            counts.append(f["markers/X"].shape[0])
        nf = min(counts)
        t = f["frames/time"][:nf].astype(float)
    except OSError as exc:
        raise _err(f"{str(p)!r} is damaged: reading its grid and frame times failed "
                   f"({_reason(exc)})") from None
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise _err(f"{str(p)!r} is not an ibframe run file this version can read "
                   f"({type(exc).__name__}: {_reason(exc)})") from None
    while nf > 1 and not t[nf - 1] > t[nf - 2]:   # a frame being appended (time not yet set)
        nf -= 1
    t = t[:nf]
    if nf == 0:
        raise _err(f"{str(p)!r} has no frames yet (a run writes its first frame when it "
                   f"starts; nothing to draw)")
    a = f.attrs
    scene = {}
    try:
        scene = json.loads(a.get("scene", "{}"))
    except (TypeError, ValueError):
        pass
    scene = scene if isinstance(scene, dict) else {}
    duration = None
    try:
        from .units import parse_quantity
        duration = parse_quantity(scene["time"]["duration"], "time")
    except Exception:
        pass
    name = a.get("scene_name", "") or ""
    name = (name.decode() if isinstance(name, bytes) else str(name)) or p.stem
    return RunInfo(path=p, stem=p.stem, name=name, solver=str(a.get("solver", "")), x=x, y=y,
                   t=t, fields=fields, kinds=kinds, offsets=offsets,
                   periodic_y=str((scene.get("domain") or {}).get("y_boundary")) == "periodic",
                   duration=duration, revision=str(a.get("git_revision", "")))


def field_values(f, info: RunInfo, field: str, i: int, rho0: float | None = None) -> np.ndarray:
    """Frame ``i`` of ``field`` (a key of :data:`FIELDS`) in its display unit, (ny, nx).

    Density is drawn as the deviation from ``rho0`` [kg/m^3] (default: the mean density of the
    run's first frame)."""
    try:
        if field == "density":
            rho = f["frames/density"][i]
            ref = _rho0(f) if rho0 is None else rho0
            return rho - ref
        u = f["frames/velocity"][i]
    except OSError as exc:
        raise _err(f"{str(info.path)!r} is damaged: reading frame {i} failed "
                   f"({_reason(exc)})") from None
    if field == "speed":
        v = np.hypot(u[0], u[1])
    elif field == "ux":
        v = u[0]
    elif field == "uy":
        v = u[1]
    else:
        v = vorticity(u, info.hx, info.hy, info.periodic_y)
    return v * FIELDS[field].scale


def _rho0(f) -> float:
    """Mean density of the run's first frame [kg/m^3]: the reference of the density deviation."""
    try:
        return float(np.mean(f["frames/density"][0]))
    except OSError as exc:
        raise _err(f"{f.filename!r} is damaged: reading frame 0 failed ({_reason(exc)})") from None


def color_range(values, diverging: bool = False) -> tuple:
    """(lo, hi) of the colour scale over an iterable of arrays: their finite min and max, or
    symmetric about 0 (+-max |v|) when ``diverging``. A flat field gets a small span around its
    value. Raises ValueError when no value is finite."""
    lo, hi = math.inf, -math.inf
    for v in values:
        v = np.asarray(v)
        fin = v[np.isfinite(v)]
        if fin.size:
            lo, hi = min(lo, float(fin.min())), max(hi, float(fin.max()))
    if lo > hi:
        raise ValueError("no finite values")
    if diverging:
        m = max(abs(lo), abs(hi))
        lo, hi = -m, m
    if hi <= lo:
        span = abs(lo) * 1e-3 if lo != 0 else 1.0
        lo, hi = (lo - span, hi + span) if (diverging or lo != 0) else (0.0, 1.0)
    return lo, hi


# --------------------------------------------------------------------------------------------
# names, sizes, safe writing

def time_labels(t, duration: float | None = None) -> list:
    """Frame times [s] as sortable, unique file-name labels in ms: zero-padded to the digits of
    the run's end (``duration`` when known, else the last frame) and with the fewest decimals
    (3 or more) that tell all frames apart, e.g. ['t0.000ms', 't0.500ms', ..., 't5.000ms']."""
    ms = np.asarray(t, dtype=float) * 1e3
    end = max(float(np.max(ms)) if ms.size else 0.0, (duration or 0.0) * 1e3)
    width_int = len(str(int(math.floor(abs(end))))) if end > 0 else 1
    for d in range(3, 10):
        s = [f"{v:.{d}f}" for v in ms]
        if len(set(s)) == len(s):
            break
    w = width_int + (d + 1 if d else 0)
    out = [f"t{v:0{w}.{d}f}ms" for v in ms]
    if len(set(out)) < len(out):                 # the same time twice: add the frame index
        out = [f"{o}_f{i:05d}" for i, o in enumerate(out)]
    return out


def figure_size(length_um: float, width_um: float) -> tuple:
    """Figure size (w, h) [inches] and colour-bar orientation for a domain ``length_um`` (x) by
    ``width_um`` (y): the image is 4.5 in tall up to 11 in wide (shorter for wide channels),
    plus room for labels, the colour bar (right of a narrow domain, below a wide one), title and
    legend. The width stays within [3, 12.5] inches, the height within [2.5, 12.5]."""
    a = float(length_um) / float(width_um)
    horizontal = a > 1.6
    h_img = 4.5
    w_img = a * h_img
    if w_img > 11.0:
        w_img, h_img = 11.0, 11.0 / a
    if horizontal:
        w, h = w_img + 1.1, h_img + 1.75
    else:
        w, h = w_img + 2.4, h_img + 1.5
    w = min(max(w, 3.0), 12.5)
    h = min(max(h, 2.5), 12.5)
    return (w, h), ("horizontal" if horizontal else "vertical")


def _tmp_name(final: Path) -> Path:
    return final.with_name(f".{final.stem}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp{final.suffix}")


def _save_atomic(final: Path, save) -> Path:
    """``save(tmp_path)`` to a temporary name beside ``final``, then rename it to ``final``; on
    any failure the temporary file is removed and ``final`` is left as it was."""
    tmp = _tmp_name(final)
    try:
        save(tmp)
        os.replace(tmp, final)
    except BaseException as exc:
        try:
            tmp.unlink()
        except OSError:
            pass
        if isinstance(exc, OSError):
            raise _err(f"writing {str(final)!r} failed ({_reason(exc)}); no partial file was "
                       f"left") from None
        raise
    return final


def _check_out_dir(out_dir: Path, default: bool) -> None:
    what = (f"the run's folder {str(out_dir)!r} (the default of --output)" if default
            else f"--output {str(out_dir)!r}")
    if out_dir.exists() and not out_dir.is_dir():
        raise _err(f"{what} is a file, not a folder; give a folder for the figures")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise _err(f"{what}: the folder cannot be created ({_reason(exc)}); give a folder "
                   f"that can be written") from None
    probe = out_dir / f".ibframe-plot-probe-{os.getpid()}-{uuid.uuid4().hex[:8]}"
    try:
        with open(probe, "wb") as fh:
            fh.write(b"x")
    except OSError as exc:
        raise _err(f"{what}: the folder cannot be written ({_reason(exc)}); give a folder "
                   f"that can be written") from None
    finally:
        try:
            probe.unlink()
        except OSError:
            pass


def _metadata(fmt: str, title: str, info: RunInfo, extra: str) -> dict:
    desc = (f"ibframe plot of {info.path.name}; run git revision {info.revision or 'unknown'}; "
            f"{extra}")
    if fmt == "png":
        return {"Title": title, "Description": desc, "Software": "ibframe"}
    if fmt == "pdf":
        return {"Title": title, "Subject": desc, "Creator": "ibframe"}
    return {"Title": title, "Description": desc, "Creator": "ibframe"}


# --------------------------------------------------------------------------------------------
# drawing

def _outlines(ax, f, info: RunInfo, i: int) -> list:
    """Cell outlines of frame i, unwrapped across the periodic x boundary and drawn at
    -L, 0, +L so a cell crossing it shows on both sides. Returns the artists."""
    if not info.kinds:
        return []
    X = f["markers/X"][i] * 1e6
    x0, x1, _, _ = info.extent
    L = x1 - x0
    off = info.offsets
    arts = []
    stroke = _stroke()
    for c in range(len(off) - 1):
        P = X[off[c]:off[c + 1]].copy()
        if len(P) == 0:
            continue
        d = np.diff(P[:, 0])
        d -= L * np.floor(d / L + 0.5)
        P[1:, 0] = P[0, 0] + np.cumsum(d)
        P = np.vstack([P, P[:1]])
        col, ls = KIND_STYLE.get(info.kinds[c], ("cyan", "-"))
        for shift in (-L, 0.0, L):
            (ln,) = ax.plot(P[:, 0] + shift, P[:, 1], ls, color=col, lw=1.1, path_effects=stroke)
            arts.append(ln)
    return arts


def _fmt_ms(t_s: float, label: str) -> str:
    """The title's time, with the decimals of the file-name label."""
    d = len(label.split("ms")[0].split(".")[1]) if "." in label else 3
    return f"{t_s * 1e3:.{d}f}"


class _Snapshot:
    """One figure of a field with cell outlines, a fixed colour scale, colour bar and legend;
    ``show(i)`` redraws it at frame i (for the GIF, the same figure is reused)."""

    def __init__(self, f, info: RunInfo, field: str, lo: float, hi: float, dpi: int,
                 labels: list, rho0: float | None):
        plt = pyplot()
        from matplotlib.lines import Line2D
        self.f, self.info, self.field, self.labels, self.rho0 = f, info, field, labels, rho0
        spec = FIELDS[field]
        x0, x1, y0, y1 = info.extent
        (w, h), orient = figure_size(x1 - x0, y1 - y0)
        self.fig = fig = plt.figure(figsize=(w, h), dpi=dpi, layout="constrained")
        self.ax = ax = fig.add_subplot()
        import matplotlib
        cmap = matplotlib.colormaps["RdBu_r" if spec.diverging else "viridis"].with_extremes(
            bad="0.6")                       # non-finite values (a run that blew up) in grey
        ny, nx = len(info.y), len(info.x)
        self.im = ax.imshow(np.zeros((ny, nx)), origin="lower", cmap=cmap, aspect="equal",
                            vmin=lo, vmax=hi, extent=(x0, x1, y0, y1), interpolation="nearest")
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_xlabel("x [µm]")
        ax.set_ylabel("y [µm]")
        label = f"{spec.label} [{spec.unit}]"
        if field == "density":
            label += rf", $\rho_0$ = {rho0:.6g} kg/m³"
        self.cbar = fig.colorbar(self.im, ax=ax, orientation=orient, label=label,
                                 shrink=0.9 if orient == "vertical" else 0.7,
                                 aspect=30 if orient == "horizontal" else 20)
        kinds = [k for k in KIND_STYLE if k in info.kinds] + \
                sorted(set(info.kinds) - set(KIND_STYLE))
        if kinds:
            handles = [Line2D([], [], color=KIND_STYLE.get(k, ("cyan", "-"))[0],
                              ls=KIND_STYLE.get(k, ("cyan", "-"))[1], lw=1.1,
                              path_effects=_stroke(),
                              label=f"{k} ({info.kinds.count(k)})") for k in kinds]
            fig.legend(handles=handles, loc="outside lower center", ncols=min(len(handles), 3),
                       fontsize=8, frameon=False)
        self.arts = []
        self.title = ax.set_title("", fontsize=10)
        self.frozen = False

    def show(self, i: int) -> None:
        self.im.set_data(field_values(self.f, self.info, self.field, i, self.rho0))
        for a in self.arts:
            a.remove()
        self.arts = _outlines(self.ax, self.f, self.info, i)
        t = self.info.t[i]
        solver = f" ({self.info.solver})" if self.info.solver else ""
        self.title.set_text(f"{self.info.name}{solver}: t = {_fmt_ms(t, self.labels[i])} ms")

    def freeze_layout(self) -> None:
        """Fix the layout after the first draw so GIF frames do not shift."""
        if not self.frozen:
            self.fig.canvas.draw()
            self.fig.set_layout_engine("none")
            self.frozen = True


def snapshot_figure(h5_path, time=None, field: str = "speed", vmin=None, vmax=None,
                    dpi: int = 150):
    """One snapshot as a matplotlib Figure (for a notebook; the caller closes it): ``field`` at
    the frame nearest to ``time`` [s] (default: the last frame), colour scale [vmin, vmax] in
    the field's display unit (default: that frame's range)."""
    f, info = open_run(h5_path)
    try:
        _check_field(info, field)
        i = len(info.t) - 1 if time is None else int(np.argmin(np.abs(info.t - float(time))))
        rho0 = _rho0(f) if field == "density" else None
        v = field_values(f, info, field, i, rho0)
        lo, hi = _resolve_range([v], FIELDS[field], vmin, vmax)
        snap = _Snapshot(f, info, field, lo, hi, dpi, time_labels(info.t, info.duration), rho0)
        snap.show(i)
        snap.fig.canvas.draw()
        return snap.fig
    finally:
        f.close()


def _check_field(info: RunInfo, field: str) -> Field:
    if field not in FIELDS:
        raise _err(f"--field {field!r} is not one of {', '.join(FIELDS)}")
    spec = FIELDS[field]
    if spec.needs not in info.fields:
        has = ", ".join(info.fields) if info.fields else "no field at all"
        other = [k for k, s in FIELDS.items() if s.needs in info.fields]
        hint = f"; choose --field {' or '.join(other)}" if other else ""
        raise _err(f"--field {field} needs the {spec.needs}, which {str(info.path)!r} did not "
                   f"save (it has: {has}; the scene's output.fields chooses what a run saves)"
                   f"{hint}")
    return spec


def _resolve_range(values, spec: Field, vmin, vmax) -> tuple:
    if vmin is not None and vmax is not None:
        lo, hi = float(vmin), float(vmax)
    else:
        try:
            lo, hi = color_range(values, spec.diverging)
        except ValueError:
            raise _err("the field has no finite value in the frames drawn (did the run blow "
                       "up?); give --vmin and --vmax to draw it anyway") from None
        lo = lo if vmin is None else float(vmin)
        hi = hi if vmax is None else float(vmax)
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise _err(f"--vmin/--vmax must be finite numbers (got {lo:g}, {hi:g} {spec.unit})")
    if lo >= hi:
        u = spec.unit
        if vmin is not None and vmax is not None:
            raise _err(f"--vmin {lo:.6g} must be below --vmax {hi:.6g} (values in {u})")
        if vmin is not None:
            raise _err(f"--vmin {lo:.6g} {u} is not below the top of the colour scale, the "
                       f"maximum {hi:.6g} {u} of the frames drawn; lower --vmin or give --vmax")
        raise _err(f"--vmax {hi:.6g} {u} is not above the bottom of the colour scale, the "
                   f"minimum {lo:.6g} {u} of the frames drawn; raise --vmax or give --vmin")
    return lo, hi


def _parse_times(times, t: np.ndarray, dt: float | None) -> list:
    """Frame indices for ``times``: None -> first, middle, last; 'all' -> every frame;
    'none' or an empty list -> no snapshot; else an iterable of seconds (numbers) or strings
    with a unit (bare strings are seconds), or one comma-separated string of them."""
    nf = len(t)
    if times is None:
        return sorted({0, nf // 2, nf - 1})
    if isinstance(times, str):
        word = times.strip().lower()
        if word == "all":
            return list(range(nf))
        if word == "none":
            return []
        if not word:
            raise _err("--times is empty; give comma-separated times such as '0.5 ms,1 ms', "
                       "'all' or 'none'")
        times = times.split(",")
    vals = [_parse_time(s) for s in times]
    if not vals:
        return []
    span = float(t[-1] - t[0])
    tol = max(0.5 * (dt or 0.0), 1e-9 * span, 1e-15)
    idx = set()
    for v in vals:
        if v < t[0] - tol or v > t[-1] + tol:
            raise _err(f"--times {v * 1e3:.6g} ms is outside the run's frames, which go from "
                       f"{t[0] * 1e3:.6g} ms to {t[-1] * 1e3:.6g} ms ({nf} frames)")
        idx.add(int(np.argmin(np.abs(t - v))))
    return sorted(idx)


def _parse_time(s) -> float:
    if isinstance(s, (int, float, np.floating, np.integer)) and not isinstance(s, bool):
        v = float(s)
    else:
        txt = str(s).strip()
        if not txt:
            raise _err("--times has an empty entry; give comma-separated times such as "
                       "'0.5 ms,1 ms' (a bare number is seconds)")
        try:
            v = float(txt)
        except ValueError:
            from .units import UnitError, parse_quantity
            try:
                v = parse_quantity(txt, "time")
            except UnitError as exc:
                raise _err(f"--times {txt!r}: {exc}; give comma-separated times such as "
                           f"'0.5 ms,1 ms' (a bare number is seconds)") from None
    if not math.isfinite(v):
        raise _err(f"--times {s!r} is not a finite time")
    return v


# --------------------------------------------------------------------------------------------
# the per-cell time series

def series_data(f, info: RunInfo) -> list:
    """The per-cell diagnostics the series draws, as [(axis label, (nf, nc) array)]: axis
    ratio (major/minor), inclination [deg], centroid y [µm], tank-treading phase [rad]
    unwrapped along time."""
    nf = len(info.t)
    try:
        g = f["cells"]
        return [("axis ratio (major/minor)", g["axis_ratio"][:nf]),
                ("inclination [°]\n(major axis vs +x)", np.degrees(g["inclination"][:nf])),
                ("centroid y [µm]", g["centroid"][:nf, :, 1] * 1e6),
                ("tank-treading phase [rad]\n(unwrapped)", np.unwrap(g["phase"][:nf], axis=0))]
    except (OSError, KeyError, IndexError, ValueError) as exc:
        raise _err(f"{str(info.path)!r}: reading /cells failed ({_reason(exc)})") from None


def _series_figure(info: RunInfo, data: list, dpi: int):
    """Every cell's diagnostics (:func:`series_data`) against time [ms], one panel each: one
    line per cell up to 10 cells, else per kind the mean and the min-max band."""
    plt = pyplot()
    nf = len(info.t)
    t_ms = info.t * 1e3
    nc = len(info.kinds)
    fig, axes = plt.subplots(len(data), 1, sharex=True, figsize=(7.0, 8.0), dpi=dpi,
                             layout="constrained")
    many = nc > 10
    for ax, (label, v) in zip(axes, data):
        if not many:
            for c in range(nc):
                ax.plot(t_ms, v[:, c], "-", marker="." if nf < 30 else None, lw=1.2,
                        color=f"C{c % 10}", label=f"cell {c} ({info.kinds[c]})")
        else:
            for j, k in enumerate(sorted(set(info.kinds))):
                sel = [c for c in range(nc) if info.kinds[c] == k]
                vk = v[:, sel]
                ax.fill_between(t_ms, vk.min(axis=1), vk.max(axis=1), color=f"C{j}", alpha=0.25,
                                lw=0)
                ax.plot(t_ms, vk.mean(axis=1), "-", color=f"C{j}", lw=1.5,
                        label=f"{k}: mean and min–max of {len(sel)}")
        ax.set_ylabel(label, fontsize=9)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("t [ms]")
    solver = f" ({info.solver})" if info.solver else ""
    axes[0].set_title(f"{info.name}{solver}: per-cell diagnostics, {nf} frames to "
                      f"t = {t_ms[-1]:.4g} ms", fontsize=10)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=min(len(labels), 4),
               fontsize=8, frameon=False)
    return fig


# --------------------------------------------------------------------------------------------
# the plot command

def plot_run(h5_path, out_dir=None, times=None, gif: bool = False, field="speed",
             fps: int = 8, *, vmin=None, vmax=None, series: bool = False, fmt: str = "png",
             dpi: int = 150, every: int = 1) -> list:
    """Figures of a run.

    Snapshots of ``field`` (a key of :data:`FIELDS`: speed, ux, uy [mm/s], vorticity [1/s],
    density deviation [kg/m^3]) with cell outlines at the frames nearest to ``times`` (numbers
    in s, strings with a unit such as '0.5 ms', 'all', or 'none' / [] for no snapshot; default
    first, middle and last frame), named ``<stem>_<field>_t<time>ms.<fmt>``. ``gif``: also an
    animation ``<stem>_<field>.gif`` of every ``every``-th frame at ``fps`` frames per second
    (frame size from ``dpi``, at most 100 dpi). ``series``:
    also ``<stem>_cells.<fmt>``, the per-cell diagnostics against time. All figures share one
    colour scale: [vmin, vmax] in the field's display unit, by default the range over every
    frame drawn (the GIF's frames included). Written to ``out_dir`` (default: the run's folder).

    Every problem is a one-line IbframeError raised before anything is written. Returns the
    list of written paths (Path).
    """
    if field not in FIELDS:
        raise _err(f"--field {field!r} is not one of {', '.join(FIELDS)}")
    if fmt not in _FORMATS:
        raise _err(f"--format {fmt!r} is not one of {', '.join(_FORMATS)}")
    for name, v, low in (("--fps", fps, 1), ("--every", every, 1), ("--dpi", dpi, 30)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < low:
            raise _err(f"{name} {v!r} must be a whole number >= {low}")
    f, info = open_run(h5_path)
    try:
        spec = _check_field(info, field)
        if series and not info.kinds:
            raise _err(f"--series draws the per-cell diagnostics, but {str(info.path)!r} has "
                       f"no cells (no /cells and /markers/X)")
        dt = None
        try:
            dt = float(f.attrs.get("dt", 0.0)) or None
        except (TypeError, ValueError):
            pass
        cells = series_data(f, info) if series else None
        idx = _parse_times(times, info.t, dt)
        gif_idx = list(range(0, len(info.t), every)) if gif else []      # frames 0, N, 2N, ...
        vmin, vmax = (None if v is None else _number(k, v, spec.unit)
                      for k, v in (("--vmin", vmin), ("--vmax", vmax)))
        rho0 = _rho0(f) if field == "density" else None
        drawn = sorted(set(idx) | set(gif_idx))
        if vmin is not None and vmax is not None:
            lo, hi = _resolve_range([], spec, vmin, vmax)
        elif not drawn:
            lo = hi = None                             # only the series: no colour scale
        else:
            lo, hi = _resolve_range((field_values(f, info, field, i, rho0) for i in drawn),
                                    spec, vmin, vmax)
        default_dir = out_dir is None
        out = Path(out_dir) if out_dir is not None else info.path.parent
        _check_out_dir(out, default_dir)
        return _draw(f, info, field, out, idx, gif_idx, lo, hi, rho0, fps, cells, fmt, dpi)
    finally:
        f.close()


def _draw(f, info, field, out, idx, gif_idx, lo, hi, rho0, fps, cells, fmt, dpi) -> list:
    plt = pyplot()
    spec = FIELDS[field]
    labels = time_labels(info.t, info.duration)
    scale = f"field={field} unit={spec.unit} vmin={lo!r} vmax={hi!r}"
    written = []
    if idx:
        snap = _Snapshot(f, info, field, lo, hi, dpi, labels, rho0)
        try:
            for i in idx:
                snap.show(i)
                p = out / f"{info.stem}_{field}_{labels[i]}.{fmt}"
                md = _metadata(fmt, snap.title.get_text(), info, f"frame {i}; {scale}")
                written.append(_save_atomic(p, lambda tmp: snap.fig.savefig(
                    tmp, format=fmt, metadata=md)))
        finally:
            plt.close(snap.fig)
    if gif_idx:
        from matplotlib.animation import PillowWriter
        gdpi = min(dpi, 100)
        snap = _Snapshot(f, info, field, lo, hi, gdpi, labels, rho0)
        p = out / f"{info.stem}_{field}.gif"

        def save(tmp):
            writer = PillowWriter(fps=fps)
            snap.show(gif_idx[0])
            snap.freeze_layout()
            with writer.saving(snap.fig, str(tmp), gdpi):
                for i in gif_idx:
                    snap.show(i)
                    writer.grab_frame()
        try:
            written.append(_save_atomic(p, save))
        finally:
            plt.close(snap.fig)
    if cells is not None:
        fig = _series_figure(info, cells, dpi)
        p = out / f"{info.stem}_cells.{fmt}"
        md = _metadata(fmt, f"{info.name}: per-cell diagnostics", info,
                       f"{len(info.kinds)} cells, {len(info.t)} frames")
        try:
            written.append(_save_atomic(p, lambda tmp: fig.savefig(tmp, format=fmt, metadata=md)))
        finally:
            plt.close(fig)
    return written


def add_plot_arguments(parser) -> None:
    """Add the arguments of ``ibframe plot`` to an argparse parser (read by :func:`cmd_plot`)."""
    parser.add_argument("run", help="the run's HDF5 file (a run still being written works too)")
    parser.add_argument("--times", metavar="T1,T2,...",
                        help="times of the snapshots, comma-separated, each with an optional "
                        "unit (a bare number is seconds), e.g. '0.5 ms,1 ms'; the nearest frames "
                        "are drawn; 'all': every frame; 'none': no snapshot (only --gif or "
                        "--series); default: first, middle and last frame")
    parser.add_argument("--field", default="speed", choices=list(FIELDS),
                        help="what to colour: speed, ux, uy [mm/s], vorticity [1/s], density "
                        "(deviation from the first frame's mean) [kg/m^3]; default speed")
    parser.add_argument("--output", metavar="DIR",
                        help="folder for the figures (created; default: beside the HDF5 file)")
    parser.add_argument("--vmin", metavar="V", help="bottom of the colour scale, in the field's "
                        "unit (default: the minimum over all frames drawn, GIF included; "
                        "-max|v| for the signed uy, vorticity, density)")
    parser.add_argument("--vmax", metavar="V", help="top of the colour scale, in the field's "
                        "unit (default: the maximum over all frames drawn; +max|v| for uy, "
                        "vorticity, density)")
    parser.add_argument("--range", metavar="LO,HI", dest="range_",
                        help="the colour scale in one option, e.g. --range=0,12 (instead of "
                        "--vmin/--vmax; write --range=-5,5 for a negative bottom)")
    parser.add_argument("--gif", action="store_true",
                        help="also write an animation of the frames, <stem>_<field>.gif")
    parser.add_argument("--fps", type=_bounded_int("--fps", 1, 60), default=8,
                        help="GIF frames per second, 1..60 (default 8)")
    parser.add_argument("--every", type=_bounded_int("--every", 1, 10 ** 6), default=1,
                        metavar="N", help="GIF: every N-th frame (default 1: all)")
    parser.add_argument("--series", action="store_true",
                        help="also draw the per-cell diagnostics against time, <stem>_cells.png "
                        "(axis ratio, inclination, centroid y, tank-treading phase)")
    parser.add_argument("--format", dest="fmt", default="png", choices=list(_FORMATS),
                        help="file format of the snapshots and the series (default png)")
    parser.add_argument("--dpi", type=_bounded_int("--dpi", 30, 1200), default=150,
                        help="resolution of raster output, 30..1200 dots per inch (default 150)")


def _bounded_int(name: str, lo: int, hi: int):
    """An argparse type: a whole number in [lo, hi], else a one-line error naming the range."""
    import argparse

    def parse(text):
        try:
            v = int(text)
        except ValueError:
            v = None
        if v is None or not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"{text!r}: must be a whole number from {lo} to "
                                             f"{hi}")
        return v
    parse.__name__ = name
    return parse


def _number(name: str, text, unit: str) -> float:
    try:
        v = float(str(text).strip())
    except ValueError:
        raise _err(f"{name} {text!r} is not a number (a value in {unit})") from None
    if not math.isfinite(v):
        raise _err(f"{name} {text!r} is not a finite number (a value in {unit})")
    return v


def cmd_plot(args) -> int:
    """``ibframe plot``: run :func:`plot_run` with the parsed arguments (see
    :func:`add_plot_arguments`); prints ``wrote PATH`` for each file written. Returns 0."""
    unit = FIELDS[args.field].unit if args.field in FIELDS else ""
    vmin = None if args.vmin is None else _number("--vmin", args.vmin, unit)
    vmax = None if args.vmax is None else _number("--vmax", args.vmax, unit)
    rng = getattr(args, "range_", None)
    if rng is not None:
        if vmin is not None or vmax is not None:
            raise _err("give either --range LO,HI or --vmin/--vmax, not both")
        parts = str(rng).split(",")
        if len(parts) != 2:
            raise _err(f"--range {rng!r}: write two numbers LO,HI in {unit}, e.g. --range=0,12")
        vmin, vmax = (_number("--range", s, unit) for s in parts)
    for p in plot_run(args.run, out_dir=args.output, times=args.times, gif=args.gif,
                      field=args.field, fps=args.fps, vmin=vmin, vmax=vmax, series=args.series,
                      fmt=args.fmt, dpi=args.dpi, every=args.every):
        print(f"wrote {p}")
    return 0


# --------------------------------------------------------------------------------------------
# an ensemble's pooled platelet histogram (ibframe ensemble)

def _save_png(fig, path: Path) -> Path:
    """Lay out ``fig``, write it to ``path`` as PNG (atomically), close it."""
    plt = pyplot()
    fig.tight_layout()
    try:
        return _save_atomic(path, lambda tmp: fig.savefig(tmp, format="png"))
    finally:
        plt.close(fig)


def plot_ensemble(result: dict, path) -> Path:
    """The pooled, folded platelet concentration of an ensemble (Crowl & Fogelson 2010, Fig. 9):
    concentration over the centre's (1: the channel's central third) against the distance from
    the nearer wall [µm], with its bootstrap band, the excess and its interval in the title;
    beside it, each run's cell-free layer at each wall by both definitions [µm].
    ``result``: :func:`ibframe.ensemble.aggregate`'s dict (with "excess")."""
    plt = pyplot()
    path = Path(path)
    ex = result["excess"]
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(9.0, 3.8), dpi=110,
                                 gridspec_kw={"width_ratios": [2, 1]})
    d = np.asarray(ex["bin_centres_m"]) * 1e6
    c = np.asarray(ex["concentration"], dtype=float)
    ci = np.asarray(ex["concentration_ci"], dtype=float)
    ax.fill_between(d, ci[0], ci[1], color="C0", alpha=0.25, lw=0,
                    label=f"{100 * ex['confidence']:.0f} % bootstrap band")
    ax.plot(d, c, "o-", color="C0", ms=3, label=f"{ex['units']} platelets pooled")
    ax.axhline(1.0, color="0.5", lw=0.8, ls="--")
    nu = result.get("excess_null")
    if nu is not None and nu.get("median") is not None:
        ax.axhline(nu["median"], color="C3", lw=0.8, ls=":",
                   label=f"excess of {nu['n_units']} uniform platelets: median {nu['median']:.2g}")
        ax.axhline(nu["upper"], color="C3", lw=0.8, ls="-.",
                   label=f"... {100 * nu['confidence']:.0f} % of them below {nu['upper']:.2g}")
    ax.set_xlabel("distance from the nearer wall [µm]")
    ax.set_ylabel("concentration / centre concentration")
    lo, hi = ex["excess_ratio_ci"]
    band = f" (CI {lo:.2g}-{hi:.2g})" if lo is not None else ""
    ax.set_title(f"near-wall excess {ex['excess_ratio']:.3g}{band}, "
                 f"t = {result['window_s'][0] * 1e3:.3g}-{result['window_s'][1] * 1e3:.3g} ms",
                 fontsize=9)
    ax.legend(fontsize=8)
    for k, (key, label) in enumerate((("cfl_membrane_um", "membranes"),
                                      ("cfl_centres_um", "centres"))):
        vals = [v for m in result["members"] for v in m[key] if v is not None]
        bx.plot(np.full(len(vals), k) + np.linspace(-0.15, 0.15, max(1, len(vals)))[:len(vals)],
                vals, "o", color=f"C{k + 1}", ms=4)
    bx.set_xticks([0, 1], ["membranes", "centres"])
    bx.set_xlim(-0.6, 1.6)
    bx.set_ylabel("cell-free layer [µm] (each run, each wall)")
    return _save_png(fig, path)


def plot_ensemble_series(result: dict, path) -> Path:
    """An ensemble against time (Crowl & Fogelson 2010, Figs. 8 and 10): the cell-free layer
    [µm] by the outermost membranes and by the cell centres (each run thin, the mean of both
    walls; the runs' mean thick), and every platelet's lateral position [µm] (one colour per
    run), the averaging window shaded; with velocity frames a fourth panel, the flow: each run's
    wall shear rate (mean of both walls, solid; the seed's 1100 1/s dotted) and its channel-mean
    velocity (dashed, right axis). ``result``: :func:`ibframe.ensemble.aggregate`'s dict
    (with "series")."""
    plt = pyplot()
    path = Path(path)
    series = result["series"]
    has_flow = [bool(np.isfinite(np.asarray(r.get("mean_velocity", [np.nan]),
                                            dtype=float)).any()) for r in series]
    flow = any(has_flow)
    fig, axs = plt.subplots(1, 4 if flow else 3, figsize=(16.0 if flow else 12.0, 3.8),
                            dpi=110)
    lo, hi = (v * 1e3 for v in result["window_s"])
    for ax, d, label in ((axs[0], "membrane", "outermost membranes"),
                         (axs[1], "centres", "cell centres")):
        runs = []
        for k, r in enumerate(series):
            t = np.asarray(r["t"]) * 1e3
            c = 0.5 * (np.asarray(r[f"cfl_{d}_bottom"]) + np.asarray(r[f"cfl_{d}_top"])) * 1e6
            ax.plot(t, c, lw=0.8, color=f"C{k % 10}", alpha=0.6)
            runs.append((t, c))
        n = min(len(t) for t, _ in runs)
        same = all(np.allclose(t[:n], runs[0][0][:n], rtol=1e-9, atol=1e-12) for t, _ in runs)
        if n and same:                 # the mean only where the runs share their frame times
            ax.plot(runs[0][0][:n], np.nanmean([c[:n] for _, c in runs], axis=0), lw=2.2,
                    color="k", label=f"mean of {len(runs)} runs")
        ax.axvspan(lo, hi, color="0.9", zorder=0)
        ax.set_xlabel("t [ms]")
        ax.set_ylabel(f"cell-free layer by {label} [µm]")
        if not any(np.isfinite(c).any() for _, c in runs):
            ax.text(0.5, 0.5, "no red cells", ha="center", va="center", transform=ax.transAxes)
        elif n and same:
            ax.legend(fontsize=8)
    for k, r in enumerate(series):
        t = np.asarray(r["t"]) * 1e3
        py = np.asarray(r["platelet_y"]) * 1e6
        for j in range(py.shape[1] if py.ndim == 2 else 0):
            axs[2].plot(t, py[:, j], lw=0.7, color=f"C{k % 10}",
                        label=f"run {r['index']} (seed {r['seed']})" if j == 0 else None)
    W = result.get("width_m")
    if W:
        axs[2].set_ylim(0, W * 1e6)
    axs[2].axvspan(lo, hi, color="0.9", zorder=0)
    axs[2].set_xlabel("t [ms]")
    axs[2].set_ylabel("platelet lateral position y [µm]")
    if any(np.asarray(r["platelet_y"]).ndim == 2 and np.asarray(r["platelet_y"]).shape[1]
           for r in series):
        axs[2].legend(fontsize=7, loc="upper right")
    else:
        axs[2].text(0.5, 0.5, "no platelets", ha="center", va="center",
                    transform=axs[2].transAxes)
    if flow:
        ax = axs[3]
        vx = ax.twinx()
        for k, (r, f) in enumerate(zip(series, has_flow)):
            if not f:
                continue
            t = np.asarray(r["t"]) * 1e3
            g = 0.5 * (np.asarray(r["wall_shear_rate_bottom"], dtype=float)
                       + np.asarray(r["wall_shear_rate_top"], dtype=float))
            ax.plot(t, g, lw=0.9, color=f"C{k % 10}")
            vx.plot(t, np.asarray(r["mean_velocity"], dtype=float) * 1e3, lw=0.9, ls="--",
                    color=f"C{k % 10}")
        ax.axhline(1100.0, color="0.4", lw=0.8, ls=":")
        ax.axvspan(lo, hi, color="0.9", zorder=0)
        ax.set_xlabel("t [ms]")
        ax.set_ylabel("wall shear rate, both walls [1/s] (solid)")
        vx.set_ylabel("mean velocity [mm/s] (dashed)")
        vx.set_ylim(bottom=0)
    return _save_png(fig, path)
