"""Whole-blood statistics (ibframe.blood) against geometry whose answer is known exactly and
against samples drawn from a known platelet distribution."""
import numpy as np
import pytest

from ibframe.blood import (cell_centroids, cell_free_layer, excess_null, folded_concentration,
                           near_wall_enrichment, near_wall_excess, wall_distance)

W, LX = 50e-6, 40e-6


def circle(cx, cy, r, n=200):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.c_[cx + r * np.cos(t), cy + r * np.sin(t)]


def draw_peaked(rng, n, lo, hi):
    """n platelet y [m] in the channel of width W whose wall distance has a density 3x the
    centre's in [lo, hi) and 1 elsewhere, at either wall with equal odds (rejection sampling)."""
    d = []
    while len(d) < n:
        x = rng.uniform(0, W / 2, n)
        keep = rng.uniform(0, 3, n) < np.where((x >= lo) & (x < hi), 3.0, 1.0)
        d.extend(x[keep])
    d = np.asarray(d[:n])
    top = rng.random(n) < 0.5
    return np.where(top, W - d, d)


def cells(*shapes):
    X = np.vstack(shapes)
    offsets = np.cumsum([0] + [len(s) for s in shapes])
    return X, offsets


def test_centroids_of_polygons_across_the_periodic_boundary():
    """A circle centred on x = 0 (half of it wrapped to x near Lx) has its centroid at x = 0;
    an unevenly sampled circle still has its geometric centre (a marker mean would not)."""
    a = circle(0.0, 10e-6, 3e-6)
    a[:, 0] %= LX
    t = np.linspace(0, 2 * np.pi, 400, endpoint=False) ** 2 / (2 * np.pi)   # crowded near t=0
    b = np.c_[20e-6 + 2e-6 * np.cos(t), 30e-6 + 2e-6 * np.sin(t)]
    X, off = cells(a, b)
    C = cell_centroids(X, off, LX)
    assert np.min(np.abs(C[0, 0] - np.array([0.0, LX]))) < 1e-12
    assert C[0, 1] == pytest.approx(10e-6, abs=1e-12)
    assert C[1] == pytest.approx([20e-6, 30e-6], abs=2e-10)
    assert abs(b.mean(axis=0)[0] - 20e-6) > 1e-7      # the marker mean is biased


def rect(x0, x1, y0, y1, step=0.05e-6):
    """A counter-clockwise rectangle outline with markers every ``step`` along its edges."""
    nx, ny = int(round((x1 - x0) / step)), int(round((y1 - y0) / step))
    xs, ys = np.linspace(x0, x1, nx, endpoint=False), np.linspace(y0, y1, ny, endpoint=False)
    return np.vstack([np.c_[xs, np.full(nx, y0)], np.c_[np.full(ny, x1), ys],
                      np.c_[x1 - (xs - x0), np.full(nx, y1)], np.c_[np.full(ny, x0), y1 - (ys - y0)]])


def test_cell_free_layer_of_cells_placed_at_known_wall_distances():
    """A row of 4 x 4 um squares side by side along the whole length, their flat bottoms 3 um
    above the bottom wall, and a row whose tops are 5 um below the top wall: by membranes the
    layers are 3 and 5 um in every slab; by centres 5 and 7 um. A platelet nearer the wall
    does not count."""
    shapes = [rect(x + 0.01e-6, x + 3.99e-6, 3e-6, 7e-6) for x in np.arange(0, LX, 4e-6)]
    shapes += [rect(x + 0.01e-6, x + 3.99e-6, W - 9e-6, W - 5e-6)
               for x in np.arange(0, LX, 4e-6)]
    shapes.append(circle(10e-6, 1.5e-6, 1e-6))          # a platelet 0.5 um off the wall
    X, off = cells(*shapes)
    rbc = np.r_[np.ones(len(shapes) - 1, bool), False]
    got = cell_free_layer(X, off, rbc, 0.0, W, LX, slab=0.5e-6, centre_slab=4e-6)
    assert got["membrane"]["bottom"] == pytest.approx(3e-6, abs=1e-12)
    assert got["membrane"]["top"] == pytest.approx(5e-6, abs=1e-12)
    assert got["centres"]["bottom"] == pytest.approx(5e-6, abs=1e-12)
    assert got["centres"]["top"] == pytest.approx(7e-6, abs=1e-12)
    assert got["empty_slabs"] == {"membrane": 0.0, "centres": 0.0}
    assert got["slabs"] == {"membrane": 80, "centres": 10}


def test_cell_free_layer_averages_over_x_and_reports_empty_slabs():
    """Two 1.6 x 2 um cells, 2 and 6 um from the bottom wall, in different parts of the
    channel: with 1 um slabs each covers two, so the membrane layer is (2 + 2 + 6 + 6) / 4 um;
    with 8 um slabs the centres layer is the mean of the two slabs holding them, (3 + 7) / 2
    um; slabs with no red cell are left out and counted (3 of 5)."""
    X, off = cells(rect(3.2e-6, 4.8e-6, 2e-6, 4e-6), rect(23.2e-6, 24.8e-6, 6e-6, 8e-6))
    got = cell_free_layer(X, off, np.array([True, True]), 0.0, W, LX, slab=1e-6,
                          centre_slab=8e-6)
    assert got["membrane"]["bottom"] == pytest.approx(4e-6, abs=1e-12)
    assert got["empty_slabs"]["membrane"] == pytest.approx(36 / 40)
    assert got["centres"]["bottom"] == pytest.approx(5e-6, abs=1e-12)
    assert got["empty_slabs"]["centres"] == pytest.approx(3 / 5)


def test_no_red_cells_gives_nan_and_bad_arguments_are_refused():
    X, off = cells(circle(5e-6, 5e-6, 1e-6))
    got = cell_free_layer(X, off, np.array([False]), 0.0, W, LX)
    assert np.isnan(got["membrane"]["bottom"]) and got["empty_slabs"]["membrane"] == 1.0
    with pytest.raises(ValueError, match="rbc has 2 entries for 1 cells"):
        cell_free_layer(X, off, np.array([True, False]), 0.0, W, LX)
    with pytest.raises(ValueError, match="must be above"):
        cell_free_layer(X, off, np.array([True]), W, 0.0, LX)
    with pytest.raises(ValueError, match="at least one platelet"):
        near_wall_excess([], 0.0, W)


def test_uniform_platelets_show_no_excess():
    """Platelets spread uniformly across the channel: concentration 1 in every bin within the
    sampling noise, the excess ratio's interval contains 1."""
    rng = np.random.default_rng(1)
    units = [rng.uniform(0, W, 50) for _ in range(400)]
    r = near_wall_excess(units, 0.0, W, bins=10, n_boot=300, seed=2)
    assert np.allclose(r["concentration"], 1.0, atol=0.1)
    lo, hi = r["excess_ratio_ci"]
    assert lo <= 1.0 + 0.05 and r["excess_ratio"] < 1.15 and hi < 1.25


def test_the_excess_of_few_uniform_platelets_is_well_above_one():
    """The peak-over-centre ratio is biased upward by noise: for 48 uniform platelets in 25
    bins its median is 2.0-2.8 (the docstring's 'about 2.4'), for 2000 it is below 1.3, and
    the null's upper quantile lies above its median."""
    few = excess_null(48, W / 2, 25, 1.19e-6, n_mc=1000, seed=3)
    many = excess_null(2000, W / 2, 25, 1.19e-6, n_mc=200, seed=3)
    assert 2.0 <= few["median"] <= 2.8 and few["upper"] > few["median"] + 0.5
    assert 1.0 < many["median"] < 1.3 and many["n_units"] == 2000


def test_near_wall_enrichment_counts_the_band_against_a_uniform_spread():
    """10 platelets at 1 um from a wall and 30 at 20 um: a quarter of them within 5 um, where
    a uniform spread over [0, W/2] puts a fifth: enrichment 1.25 exactly, inside its interval;
    with d_min = 1 um the uniform fraction is 4/24; uniform samples give 1 to 3 %."""
    units = [np.array([1e-6])] * 5 + [np.array([W - 1e-6])] * 5 + [np.array([20e-6])] * 30
    r = near_wall_enrichment(units, 0.0, W, 5e-6, 0.0, n_boot=500, seed=1)
    assert r["fraction"] == pytest.approx(0.25) and r["ratio"] == pytest.approx(1.25)
    assert r["ratio_ci"][0] < 1.25 < r["ratio_ci"][1]
    r1 = near_wall_enrichment(units, 0.0, W, 5e-6, 1e-6, n_boot=10)
    assert r1["uniform_fraction"] == pytest.approx(4 / 24)
    rng = np.random.default_rng(4)
    u = near_wall_enrichment([rng.uniform(0, W, 20) for _ in range(2000)], 0.0, W, 5e-6,
                             n_boot=10)
    assert u["ratio"] == pytest.approx(1.0, abs=0.03)
    with pytest.raises(ValueError, match="d_min"):
        near_wall_enrichment(units, 0.0, W, 5e-6, 6e-6)


def test_a_known_near_wall_peak_is_found_with_its_height_and_place():
    """Platelet wall distances drawn from a density that is 3x the centre's in [2, 4) um from
    the wall and 1 elsewhere (both walls): with 10 bins of 2.5 um, the bin [2.5, 5) um holds
    the 3x band over 1.5 of its 2.5 um: expected concentration (1.5 x 3 + 1 x 1) / 2.5 = 2.2
    at 3.75 um; the 95 % interval contains it and is narrower than 0.4."""
    rng = np.random.default_rng(3)
    units = [draw_peaked(rng, 20, 2e-6, 4e-6) for _ in range(1500)]
    r = near_wall_excess(units, 0.0, W, bins=10, n_boot=300, seed=4)
    assert r["peak_distance_m"] == pytest.approx(3.75e-6)
    assert r["excess_ratio"] == pytest.approx(2.2, abs=0.15)
    lo, hi = r["excess_ratio_ci"]
    assert lo < 2.2 < hi and hi - lo < 0.4
    assert r["units"] == 1500 and r["samples"] == 30000


def test_every_platelet_counts_once_whatever_its_samples():
    """Two platelets, one sampled 100 times near the wall and one once at the centre: with
    units weighted 1/len each contributes the same total weight."""
    units = [np.full(100, 1e-6), np.array([W / 2])]
    c, conc = folded_concentration(wall_distance(np.r_[units[0], units[1]], 0.0, W), W / 2, 2,
                                   np.r_[np.full(100, 0.01), 1.0])
    assert conc[0] == pytest.approx(1.0) and conc[-1] == pytest.approx(1.0)
    r = near_wall_excess(units, 0.0, W, bins=2, n_boot=10)
    assert r["excess_ratio"] == pytest.approx(1.0)


def test_blood_series_reads_a_run_output(tmp_path):
    """A short LBM run with one red cell and one platelet: the series read from the HDF5 file
    equal the statistics of the simulation's own marker positions at the last frame (to
    round-off), and the first frame's membrane layer is the rest shape's lowest point."""
    import warnings

    from ibframe.blood import blood_series
    from ibframe.scene import load_scene
    from ibframe.simulation import build
    raw = {"name": "blood", "solver": "lbm",
           "domain": {"length": "20 um", "width": "20 um", "h": "0.5 um"},
           "fluid": {"viscosity": "1.2 cP"},
           "flow": {"drive": "couette", "top_wall_velocity": "1 mm/s",
                    "bottom_wall_velocity": "-1 mm/s"},
           "time": {"dt": "1e-7 s", "duration": "2e-6 s"},
           "output": {"directory": str(tmp_path), "interval": "1e-6 s", "profile_plot": False},
           "cells": [{"kind": "rbc", "preset": "reduced", "center": ["10 um", "6 um"]},
                     {"kind": "platelet", "center": ["4 um", "15 um"]}]}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim = build(load_scene(raw))
        X0 = sim.structures.X[sim.structures.slice(sim.structures.structures.index(sim.cells))]
        low0 = X0[sim.cells.cell_slice(0), 1].min()
        sim.run()
    X = sim.structures.X[sim.structures.slice(sim.structures.structures.index(sim.cells))]
    s = blood_series(tmp_path / "blood.h5")
    assert len(s["t"]) == 3 and s["t"][-1] == pytest.approx(2e-6)
    off = sim.cells.body_offsets()
    ref = cell_free_layer(X, off, np.array([True, False]), 0.0, 20e-6, 20e-6)
    assert s["cfl_membrane_bottom"][-1] == pytest.approx(ref["membrane"]["bottom"], rel=1e-12)
    assert s["cfl_centres_top"][-1] == pytest.approx(ref["centres"]["top"], rel=1e-12)
    assert s["platelet_y"][-1, 0] == pytest.approx(cell_centroids(X, off, 20e-6)[1, 1],
                                                   rel=1e-12)
    # slabs that hold the cell's lowest arc: the mean is at or above the lowest point
    assert low0 <= s["cfl_membrane_bottom"][0] < low0 + 1e-6
    # the closest approach of any membrane (the red cell's below, the platelet's above)
    assert s["wall_gap_bottom"][0] == low0 and s["wall_gap_bottom"][-1] == X[:, 1].min()
    assert s["wall_gap_top"][-1] == pytest.approx(20e-6 - X[:, 1].max(), rel=1e-12)


def test_wall_shear_rates_are_exact_for_poiseuille_plus_couette():
    """u = G y (W - y) / (2 mu) + u_b + (u_t - u_b) y / W on nodes (j + 1/2) h: the three-point
    wall slope (from the wall and its two nodes, or from nodes 2-4) equals the analytic G W / (2 mu) + (u_t - u_b) / W at the bottom and
    G W / (2 mu) - (u_t - u_b) / W at the top (to round-off), on every frame of a stack."""
    from ibframe.blood import wall_shear_rates
    h, ny, mu = 0.25e-6, 80, 1.2e-3
    W = ny * h
    y = (np.arange(ny) + 0.5) * h
    rows = []
    for G, ub, ut in ((5.28e4, 0.0, 0.0), (1e4, -1e-3, 2e-3)):
        rows.append(G * y * (W - y) / (2 * mu) + ub + (ut - ub) * y / W)
        for skip in (0, 2):
            b, t = wall_shear_rates(rows[-1], h, ub, ut, skip)
            assert b == pytest.approx(G * W / (2 * mu) + (ut - ub) / W, rel=1e-9)
            assert t == pytest.approx(G * W / (2 * mu) - (ut - ub) / W, rel=1e-9)
    b, t = wall_shear_rates(np.array(rows[:1] * 3), h)
    assert b.shape == (3,) and np.allclose(b, 5.28e4 * W / (2 * mu), rtol=1e-10)


@pytest.mark.parametrize("solver,bound", [("lbm", 2e-3), ("fftns", 0.05)])
def test_a_developed_start_is_the_steady_profile_and_its_wall_shear_rate_is_read_back(
        solver, bound, tmp_path):
    """flow.initial = 'developed' at 1100 1/s in the seed's 50 um channel, h = 1 um, 1 ms: the
    profile at t = 0 is the steady Poiseuille one (to round-off), and at the end within
    ``bound`` of it (relative L2; the FFT solver's tethered walls: measured 2026-12-18, 0.041
    at 3 ms from a developed start and from rest alike); the wall shear rate blood_series
    reads from the file is 1100 1/s at t = 0 (to round-off) and within 1 % at the end at both
    walls (measured: 1100 on both solvers; the FFT's rises to 1113 at 0.2 ms while its walls
    build their force); the channel-mean velocity it reads is the parabola's gamma W / 6."""
    import warnings

    from ibframe.blood import blood_series
    from ibframe.scene import load_scene
    from ibframe.simulation import build
    raw = {"name": "dev", "solver": solver,
           "domain": {"length": "10 um", "width": "50 um", "h": "1 um"},
           "fluid": {"viscosity": "1.2 cP"},
           "flow": {"drive": "wall_shear_rate", "wall_shear_rate": "1100 1/s",
                    "initial": "developed"},
           "time": {"dt": "1e-7 s", "duration": "1e-3 s"},
           "output": {"directory": str(tmp_path), "interval": "5e-4 s", "profile_plot": False},
           "cells": [{"kind": "platelet", "center": ["5 um", "25 um"]}]}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim = build(load_scene(raw))
        y, ux, ex = sim.model.profile()
        assert np.linalg.norm(ux - ex) / np.linalg.norm(ex) < 1e-12
        sim.run(progress=False)
    y, ux, ex = sim.model.profile()
    assert np.linalg.norm(ux - ex) / np.linalg.norm(ex) < bound
    s = blood_series(tmp_path / "dev.h5")
    assert s["wall_shear_rate_bottom"][0] == pytest.approx(1100, rel=1e-9)
    assert s["wall_shear_rate_bottom"][-1] == pytest.approx(1100, rel=0.01)
    assert s["wall_shear_rate_top"][-1] == pytest.approx(1100, rel=0.01)
    # the channel-mean velocity: the parabola's gamma W / 6 (its midpoint-node mean to 0.1 %)
    assert s["mean_velocity"][0] == pytest.approx(1100 * 50e-6 / 6, rel=1e-3)
    assert s["mean_velocity"][-1] == pytest.approx(1100 * 50e-6 / 6, rel=max(bound, 1e-3) + 0.01)


def test_the_bootstrap_intervals_cover_the_true_value_at_about_their_rate():
    """Coverage on synthetic data with a known answer: platelet wall distances from a density
    3x the centre's in [2.5, 5) um of each wall and 1 elsewhere (100 experiments of 300
    platelets, one sample each, 100 resamples). The true excess (10 bins of 2.5 um) is 3 at
    3.75 um and the true enrichment within 5 um is (10 / 30) / (5 / 25) = 5/3. The 95 %
    intervals must contain them in 85-100 % of the experiments (binomial sd 2.2 %: a correct
    interval fails this in < 1e-4 of seeds; an interval half as wide covers ~68 %). Measured
    with 200 experiments of 400 platelets, 200 resamples: 0.92 (enrichment), 0.935 (excess,
    and the peak bin's concentration): the percentile bootstrap's usual slight undercoverage."""
    rng = np.random.default_rng(11)
    M = 100
    cover_excess = cover_enrichment = 0
    for m in range(M):
        units = [np.atleast_1d(v) for v in draw_peaked(rng, 300, 2.5e-6, 5e-6)]
        r = near_wall_excess(units, 0.0, W, bins=10, n_boot=100, seed=m)
        cover_excess += r["excess_ratio_ci"][0] <= 3.0 <= r["excess_ratio_ci"][1]
        e = near_wall_enrichment(units, 0.0, W, 5e-6, 0.0, n_boot=100, seed=m)
        cover_enrichment += e["ratio_ci"][0] <= 5 / 3 <= e["ratio_ci"][1]
    assert 0.85 <= cover_excess / M <= 1.0
    assert 0.85 <= cover_enrichment / M <= 1.0
