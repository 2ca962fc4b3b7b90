"""Whole-blood statistics of a channel run: the cell-free layer near each wall and the platelets'
lateral distribution with its near-wall excess (Crowl & Fogelson 2010, section 4.2, Figs. 6-10).

Everything here takes plain arrays (marker positions, per-cell offsets, centroids) in SI units,
so it reads a live simulation and an HDF5 output alike. The channel's walls are at y = y_bottom
and y = y_top [m]; x is periodic with length Lx [m].

**Cell-free layer** (:func:`cell_free_layer`), by the two definitions the seed discusses
(section 4.2; it reads its own Fig. 6 by the first and Bagchi's 2007 channel by the second):

* ``membrane``: the channel is cut into x-slabs of width ``slab``; in each, the distance from
  the wall to the nearest red-cell membrane point is the local thickness; the layer is the mean
  over the slabs that hold red-cell markers (the fraction that hold none is reported);
* ``centres``: the same with the red cells' centroids instead of their markers, over slabs of
  width ``centre_slab`` (a cell diameter by default: about one centre per slab near the wall).

**Near-wall excess** (:func:`near_wall_excess`): the platelets' centroid positions, folded onto
the distance d from the nearer wall (both walls pooled, as the seed's Fig. 9 histograms are
symmetric), histogrammed over [0, W/2]; the concentration is normalised by its mean over the
channel's central third (d >= W/3), so 1 is the centre's concentration; the excess is the peak
concentration outside that central third over the centre's, and the peak's distance from the
wall is its bin's centre. Confidence intervals by bootstrap over *units* (one unit: one
platelet's samples in one run): samples of one platelet over time are correlated, so resampling
single samples would understate the spread.

**The excess of no excess** (:func:`excess_null`): the peak-over-centre ratio is the largest of
many noisy bins over a noisy mean, so it exceeds 1 even for platelets spread uniformly: with 48
platelets, one sample each, in 25 bins of 1 um, its median is about 2.4 and its 95th
percentile about 4 (measured by this function). A measured excess means something only against
that null, and against the same statistic in the first frame of the same runs.

**Near-wall enrichment** (:func:`near_wall_enrichment`): a statistic with little of that bias,
the fraction of the platelets' samples within ``within`` of a wall over the fraction a uniform
spread over the accessible distances [d_min, W/2] would put there, (within - d_min) /
(W/2 - d_min); 1 is no enrichment. Intervals by the same bootstrap over units.
"""
from __future__ import annotations

import numpy as np

#: the red cell's diameter in Crowl & Fogelson 2010 (Table I: 7.82 um) [m]: the default slab of
#: the centres definition
RBC_DIAMETER = 7.82e-6


def cell_centroids(X: np.ndarray, offsets: np.ndarray, Lx: float) -> np.ndarray:
    """(ncells, 2) centroids [m] of the cells' marker polygons (X: (N, 2) positions [m], cell i's
    markers X[offsets[i]:offsets[i + 1]]), each cell unwrapped across the periodic x boundary
    (length Lx) before averaging and the result wrapped into [0, Lx). Polygon (area) centroids,
    not marker means, so uneven marker spacing does not bias them."""
    X = np.asarray(X, dtype=float)
    out = np.empty((len(offsets) - 1, 2))
    for i in range(len(offsets) - 1):
        P = X[offsets[i]:offsets[i + 1]].copy()
        P[:, 0] = P[0, 0] + (P[:, 0] - P[0, 0] + Lx / 2) % Lx - Lx / 2
        x, y = P[:, 0], P[:, 1]
        xn, yn = np.roll(x, -1), np.roll(y, -1)
        cross = x * yn - xn * y
        A = cross.sum() / 2
        if abs(A) < 1e-30:
            out[i] = P.mean(axis=0)
        else:
            out[i] = ((x + xn) * cross).sum() / (6 * A), ((y + yn) * cross).sum() / (6 * A)
    out[:, 0] %= Lx
    return out


def _slab_min(x: np.ndarray, d: np.ndarray, Lx: float, slab: float) -> tuple[np.ndarray, int]:
    """Per x-slab (width about ``slab``, a whole number of slabs across Lx), the smallest d of
    the points in it; NaN where a slab holds none. Returns (minima, number of slabs)."""
    n = max(1, int(round(Lx / slab)))
    k = np.minimum((np.mod(x, Lx) / Lx * n).astype(int), n - 1)
    m = np.full(n, np.inf)
    np.minimum.at(m, k, d)
    m[~np.isfinite(m)] = np.nan
    return m, n


def cell_free_layer(X: np.ndarray, offsets: np.ndarray, rbc: np.ndarray, y_bottom: float,
                    y_top: float, Lx: float, slab: float = 1e-6,
                    centre_slab: float = RBC_DIAMETER) -> dict:
    """The cell-free-layer thickness [m] near each wall by both definitions (module docstring).

    X : (N, 2) marker positions [m]; offsets : (ncells + 1,) marker offsets of the cells;
    rbc : (ncells,) bool, which cells are red cells; y_bottom, y_top : the walls [m]; Lx : the
    periodic length [m]; slab, centre_slab : x-slab widths [m] of the two definitions.

    Returns {"membrane": {"bottom", "top"}, "centres": {"bottom", "top"} (m, NaN when no red
    cell is in the channel), "empty_slabs": {"membrane", "centres"} (the fraction of slabs that
    hold no red-cell point at all: left out of the means), "slabs": {"membrane", "centres"}}."""
    X = np.asarray(X, dtype=float)
    offsets = np.asarray(offsets)
    rbc = np.asarray(rbc, dtype=bool)
    if len(rbc) != len(offsets) - 1:
        raise ValueError(f"rbc has {len(rbc)} entries for {len(offsets) - 1} cells")
    if not y_top > y_bottom:
        raise ValueError(f"y_top {y_top!r} must be above y_bottom {y_bottom!r}")
    idx = np.concatenate([np.arange(offsets[i], offsets[i + 1]) for i in np.flatnonzero(rbc)]) \
        if rbc.any() else np.zeros(0, dtype=int)
    P = X[idx]
    C = cell_centroids(X, offsets, Lx)[rbc] if rbc.any() else np.zeros((0, 2))
    out = {"membrane": {}, "centres": {}, "empty_slabs": {}, "slabs": {}}
    for name, pts, width in (("membrane", P, slab), ("centres", C, centre_slab)):
        if len(pts) == 0:
            out[name] = {"bottom": float("nan"), "top": float("nan")}
            out["empty_slabs"][name] = 1.0
            out["slabs"][name] = max(1, int(round(Lx / width)))
            continue
        lo, n = _slab_min(pts[:, 0], pts[:, 1] - y_bottom, Lx, width)
        hi, _ = _slab_min(pts[:, 0], y_top - pts[:, 1], Lx, width)
        out[name] = {"bottom": float(np.nanmean(lo)), "top": float(np.nanmean(hi))}
        out["empty_slabs"][name] = float(np.mean(np.isnan(lo)))
        out["slabs"][name] = n
    return out


def wall_distance(y: np.ndarray, y_bottom: float, y_top: float) -> np.ndarray:
    """Distance [m] of each y from the nearer wall (the fold of the channel about its centre)."""
    y = np.asarray(y, dtype=float)
    return np.minimum(y - y_bottom, y_top - y)


def folded_concentration(d: np.ndarray, half_width: float, bins: int,
                         weights: "np.ndarray | None" = None) -> tuple[np.ndarray, np.ndarray]:
    """(bin centres [m], concentration) of the wall distances d over [0, half_width] in
    ``bins`` equal bins, normalised by the mean over the bins in the channel's central third
    (the middle third of the full width: d >= 2/3 half_width): 1 is the centre's
    concentration. NaN throughout when the central third is empty."""
    edges = np.linspace(0.0, half_width, bins + 1)
    counts, _ = np.histogram(np.clip(d, 0.0, half_width), bins=edges, weights=weights)
    centres = 0.5 * (edges[1:] + edges[:-1])
    central = centres >= half_width / 3 * 2
    ref = counts[central].mean() if central.any() else 0.0
    conc = counts / ref if ref > 0 else np.full(bins, np.nan)
    return centres, conc


def _excess(d_units: list, half_width: float, bins: int, weights=None) -> tuple[float, float,
                                                                            np.ndarray]:
    d = np.concatenate(d_units) if d_units else np.zeros(0)
    w = np.concatenate(weights) if weights is not None else None
    c, conc = folded_concentration(d, half_width, bins, w)
    outside = c < half_width / 3 * 2
    if not np.isfinite(conc).all() or not outside.any():
        return float("nan"), float("nan"), conc
    k = int(np.argmax(np.where(outside, conc, -np.inf)))
    return float(conc[k]), float(c[k]), conc


def near_wall_excess(units: list, y_bottom: float, y_top: float, bins: int = 25,
                     n_boot: int = 2000, confidence: float = 0.95,
                     seed: "int | None" = 0) -> dict:
    """The platelets' near-wall excess with bootstrap confidence intervals (module docstring).

    units : list of 1-D arrays, each one platelet's centroid y [m] sampled over the averaging
    window of one run (any number of samples; each unit is weighted by 1/len so that every
    platelet counts once). bins : histogram bins over the half-width. n_boot : bootstrap
    resamples of the units. confidence : the interval's level.

    Returns {"bin_centres_m" (bins,), "concentration" (bins,), "excess_ratio", "peak_distance_m",
    "excess_ratio_ci" [lo, hi], "peak_distance_ci_m" [lo, hi], "concentration_ci" (2, bins),
    "units", "samples", "n_boot", "confidence"}."""
    if not units:
        raise ValueError("near_wall_excess needs at least one platelet's samples")
    if not 0 < confidence < 1:
        raise ValueError(f"confidence {confidence!r} must be between 0 and 1")
    half = (y_top - y_bottom) / 2
    d_units = [wall_distance(np.atleast_1d(u), y_bottom, y_top) for u in units]
    w_units = [np.full(len(u), 1.0 / len(u)) for u in d_units]
    ratio, peak, conc = _excess(d_units, half, bins, w_units)
    rng = np.random.default_rng(seed)
    n = len(d_units)
    ratios, peaks, concs = [], [], []
    for _ in range(n_boot):
        pick = rng.integers(0, n, n)
        r, p, c = _excess([d_units[i] for i in pick], half, bins, [w_units[i] for i in pick])
        ratios.append(r)
        peaks.append(p)
        concs.append(c)
    q = [(1 - confidence) / 2 * 100, (1 + confidence) / 2 * 100]
    ratios, peaks, concs = np.asarray(ratios), np.asarray(peaks), np.asarray(concs)
    ok = np.isfinite(ratios)
    centres = folded_concentration(np.zeros(0), half, bins)[0]
    return {"bin_centres_m": centres, "concentration": conc, "excess_ratio": ratio,
            "peak_distance_m": peak,
            "excess_ratio_ci": np.percentile(ratios[ok], q).tolist() if ok.any() else [None] * 2,
            "peak_distance_ci_m": np.percentile(peaks[ok], q).tolist() if ok.any() else [None] * 2,
            "concentration_ci": np.nanpercentile(concs, q, axis=0) if ok.any()
            else np.full((2, bins), np.nan),
            "units": n, "samples": int(sum(len(u) for u in d_units)), "n_boot": n_boot,
            "confidence": confidence}


def wall_shear_rates(ux: np.ndarray, h: float, u_bottom: float = 0.0, u_top: float = 0.0,
                     skip: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Shear rates [1/s] at the bottom and top walls of x-averaged profiles ``ux`` (..., ny)
    [m/s] on nodes y = (j + 1/2) h (walls at y = 0 and ny h, moving at u_bottom, u_top [m/s]).

    ``skip = 0`` (sharp walls: the LBM's halfway bounce-back): the slope at the wall of the
    parabola through the wall velocity and the two nearest nodes, du/dy = (9 (u_1 - u_w) -
    (u_2 - u_w)) / (3 h). ``skip = k > 0`` (walls smeared by the delta kernel: the FFT solver's
    tethered points, whose spread force reaches k = support / 2 nodes into the channel): the
    slope at the wall of the parabola through nodes k, k + 1, k + 2, which does not use the
    wall velocity. Both are exact for plane Poiseuille plus Couette flow. The sign is that of
    the flow's shear (positive at both walls for flow in +x). Crowl & Fogelson 2010 measure the
    wall shear rate as the time average of this gradient (section 4.2)."""
    ux = np.asarray(ux, dtype=float)
    if skip <= 0:
        d1, d2 = ux[..., 0] - u_bottom, ux[..., 1] - u_bottom
        e1, e2 = ux[..., -1] - u_top, ux[..., -2] - u_top
        return (9 * d1 - d2) / (3 * h), (9 * e1 - e2) / (3 * h)
    y = (skip + np.arange(3) + 0.5) * h
    slope = np.linalg.inv(np.vander(y, 3, increasing=True))[1]   # d/dy at y = 0 of the fit
    bottom = ux[..., skip:skip + 3] @ slope
    top = ux[..., ::-1][..., skip:skip + 3] @ slope
    return bottom, top


def scene_wall_shear_rates(scene, ux_mean: np.ndarray, h: float) -> tuple[np.ndarray,
                                                                            np.ndarray]:
    """:func:`wall_shear_rates` [1/s] at the bottom and top walls of a scene's x-averaged
    profiles ``ux_mean`` (..., ny) [m/s] on its physical rows y = (j + 1/2) h [m], with the
    scene's wall velocities and, on the FFT solver (walls of tethered IB points), the nodes
    their spread force reaches skipped (half the delta kernel's support)."""
    from .delta import DELTA_KERNELS
    from .flow import drive_of
    walls = drive_of(scene).walls
    skip = 0 if scene.solver == "lbm" else DELTA_KERNELS[scene.ib.delta].support // 2
    return wall_shear_rates(ux_mean, h, walls.bottom_velocity[0], walls.top_velocity[0], skip)


def blood_series(path, slab: float = 1e-6, centre_slab: float = RBC_DIAMETER) -> dict:
    """The cell-free layer and the platelets' lateral positions in every saved frame of a run's
    HDF5 output (``/markers/X``, ``/cells/kind``, ``/cells/offsets``; walls at y = 0 and
    y = domain.width of the scene stored with it).

    Returns {"t" (frames,) [s], "cfl_membrane_bottom", "cfl_membrane_top", "cfl_centres_bottom",
    "cfl_centres_top" (frames,) [m], "platelet_y" (frames, n_platelets) [m] (polygon
    centroids), "wall_shear_rate_bottom", "wall_shear_rate_top" (frames,) [1/s]
    (:func:`wall_shear_rates` of the x-averaged velocity; NaN without velocity frames),
    "wall_gap_bottom", "wall_gap_top" (frames,) [m] (the closest approach of any cell's
    membrane to each wall: what the grid must resolve there),
    "mean_velocity" (frames,) [m/s] (the x-velocity averaged over the channel's nodes: the flow
    rate per width; NaN without velocity frames), "width_m", "length_m"}. Raises ValueError for
    a run without cells or walls."""
    import json

    from .io import open_for_reading
    with open_for_reading(path) as f:       # a run still being written too
        if "markers" not in f:
            raise ValueError(f"{str(path)!r} has no cells (no /markers group)")
        dom = json.loads(f.attrs["scene"])["domain"]
        X = f["markers/X"][...]
        kinds = [k.decode() for k in f["cells/kind"][...]]
        offsets = f["cells/offsets"][...]
        t = f["frames/time"][:len(X)]
        scene_json = f.attrs["scene"]
        ux_mean = None
        if "frames/velocity" in f and "grid/y" in f:
            vel = f["frames/velocity"]
            ux_mean = np.array([vel[n, 0].mean(axis=-1) for n in range(min(len(X), len(vel)))])
            y_nodes = f["grid/y"][...]
    from .units import parse_quantity
    if dom.get("y_boundary", "walls") != "walls":
        raise ValueError(f"{str(path)!r}: a periodic box has no walls, so no cell-free layer")
    W = parse_quantity(dom["width"], "length") if isinstance(dom["width"], str) \
        else float(dom["width"])
    L = parse_quantity(dom["length"], "length") if isinstance(dom["length"], str) \
        else float(dom["length"])
    rbc = np.array([k == "rbc" for k in kinds])
    plt_ = np.array([k == "platelet" for k in kinds])
    out = {k: np.full(len(X), np.nan) for k in ("cfl_membrane_bottom", "cfl_membrane_top",
                                                 "cfl_centres_bottom", "cfl_centres_top")}
    out["platelet_y"] = np.full((len(X), int(plt_.sum())), np.nan)
    n_cell_markers = int(offsets[-1])
    out["wall_gap_bottom"] = X[:, :n_cell_markers, 1].min(axis=1) if n_cell_markers else \
        np.full(len(X), np.nan)
    out["wall_gap_top"] = W - X[:, :n_cell_markers, 1].max(axis=1) if n_cell_markers else \
        np.full(len(X), np.nan)
    for n, Xn in enumerate(X):
        c = cell_free_layer(Xn, offsets, rbc, 0.0, W, L, slab, centre_slab)
        for d in ("membrane", "centres"):
            for w in ("bottom", "top"):
                out[f"cfl_{d}_{w}"][n] = c[d][w]
        if plt_.any():
            out["platelet_y"][n] = cell_centroids(Xn, offsets, L)[plt_, 1]
    for w in ("bottom", "top"):
        out[f"wall_shear_rate_{w}"] = np.full(len(X), np.nan)
    out["mean_velocity"] = np.full(len(X), np.nan)
    if ux_mean is not None and len(ux_mean):
        out["mean_velocity"][:len(ux_mean)] = ux_mean.mean(axis=-1)
    if ux_mean is not None and len(y_nodes) > 2:
        from .scene import load_scene
        b, tp = scene_wall_shear_rates(load_scene(json.loads(scene_json)), ux_mean,
                                       float(y_nodes[1] - y_nodes[0]))
        out["wall_shear_rate_bottom"] = np.concatenate([b, np.full(len(X) - len(b), np.nan)])
        out["wall_shear_rate_top"] = np.concatenate([tp, np.full(len(X) - len(tp), np.nan)])
    out.update(t=t, width_m=W, length_m=L)
    return out


def excess_null(n_units: int, half_width: float, bins: int = 25, d_min: float = 0.0,
                n_mc: int = 2000, confidence: float = 0.95, seed: "int | None" = 0) -> dict:
    """The near-wall excess (:func:`near_wall_excess`'s ratio) of ``n_units`` platelets with one
    sample each drawn uniformly over the wall distances [d_min, half_width] [m], ``n_mc`` times.
    Returns {"median", "upper" (the ``confidence`` quantile), "n_units", "bins", "n_mc"}: what
    the statistic gives when there is no excess. Time-averaged units scatter less, so for them
    this null is an upper bound."""
    rng = np.random.default_rng(seed)
    vals = []
    for _ in range(n_mc):
        d = rng.uniform(d_min, half_width, n_units)
        vals.append(_excess([d], half_width, bins)[0])
    vals = np.asarray(vals)
    vals = vals[np.isfinite(vals)]
    return {"median": float(np.median(vals)) if len(vals) else None,
            "upper": float(np.quantile(vals, confidence)) if len(vals) else None,
            "n_units": int(n_units), "bins": int(bins), "n_mc": int(n_mc),
            "confidence": confidence}


def near_wall_enrichment(units: list, y_bottom: float, y_top: float, within: float = 5e-6,
                         d_min: float = 0.0, n_boot: int = 2000, confidence: float = 0.95,
                         seed: "int | None" = 0) -> dict:
    """The platelets' near-wall enrichment (module docstring): units as in
    :func:`near_wall_excess` (each one platelet's centroid y samples [m], weighted to count
    once); ``within`` [m] the near-wall band; ``d_min`` [m] the smallest wall distance a
    centroid can have (a platelet's radius). Returns {"ratio", "ratio_ci" [lo, hi],
    "fraction" (of the samples within the band), "uniform_fraction", "within_m", "d_min_m",
    "units"}."""
    if not units:
        raise ValueError("near_wall_enrichment needs at least one platelet's samples")
    half = (y_top - y_bottom) / 2
    if not 0 <= d_min < within <= half:
        raise ValueError(f"need 0 <= d_min ({d_min!r}) < within ({within!r}) <= W/2 ({half!r})")
    uniform = (within - d_min) / (half - d_min)
    near = np.array([np.mean(wall_distance(np.atleast_1d(u), y_bottom, y_top) <= within)
                     for u in units])
    frac = float(near.mean())
    rng = np.random.default_rng(seed)
    boot = np.array([near[rng.integers(0, len(near), len(near))].mean() for _ in range(n_boot)])
    q = [(1 - confidence) / 2, (1 + confidence) / 2]
    return {"ratio": frac / uniform, "ratio_ci": (np.quantile(boot, q) / uniform).tolist(),
            "fraction": frac, "uniform_fraction": uniform, "within_m": within,
            "d_min_m": d_min, "units": len(units), "confidence": confidence}
