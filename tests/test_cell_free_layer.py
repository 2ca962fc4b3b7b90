"""The cell-free-layer case (validation/cases/cell_free_layer.py) on a small channel: the same
packed cells on every grid, the layer at t = 0 the same on both grids to within the marker
discretisation, the selection of the coarsest grid, and bad options refused."""
import warnings

import numpy as np
import pytest

from ibframe.scene import load_scene
from ibframe.simulation import build
from validation.cases import cell_free_layer as cf

SMALL = dict(resolutions=(32, 40), width=16.0, length=16.0, hematocrit=0.2, t_end=5e-5,
             sample=1e-5, threads=1)


def test_every_grid_runs_the_same_cells_and_starts_with_the_same_layer():
    """Packed once on the coarsest grid: both grids' scenes hold the same cells at the same
    centres and angles; at t = 0 both runs' layers (by membranes and by centres, both walls)
    agree within 0.05 um (the outlines differ only in their markers, h/2 apart); the dt of
    each grid is at most the LBM's at the seed's tau; the run's layer is the mean over the
    later half of its samples; the flow recorded at t = 0 is the developed parabola's (wall
    shear rate 1100 1/s at both walls to 0.1 %, mean velocity gamma W / 6 to 1 %); the packing
    keeps every red-cell marker at least h (of the coarsest grid) from the walls."""
    o = cf.Options(**SMALL)
    cells = cf.packed_cells(o)
    assert len(cells) >= 3
    built = []
    for n in o.resolutions:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            built.append(build(load_scene(cf.channel_scene(o, n, 1e-8, cells))))
    a, b = ([(c.kind, c.center, c.angle_deg) for c in s.scene.cells] for s in built)
    assert a == b
    r = cf.run(o)
    first = [np.asarray(x["series"]["cfl_um"][0]) for x in r["runs"]]
    assert np.allclose(first[0], first[1], atol=0.05)
    for x in r["runs"]:
        h = x["h_m"]
        assert x["dt_s"] <= (cf.cm.SEED_TAU - 0.5) * h * h / (3 * 1.2e-6) * (1 + 1e-12)
        v = np.asarray(x["series"]["cfl_um"], dtype=float)
        t = np.asarray(x["series"]["t_s"])
        use = t >= o.t_end / 2 - 1e-12
        assert x["cfl_membrane_mean_um"] == pytest.approx(np.nanmean(v[use][:, :2]), rel=1e-12)
        assert x["series"]["wall_shear_rate_1_s"][0] == pytest.approx([1100.0] * 2, rel=1e-3)
        assert x["mean_velocity_start_m_s"] == pytest.approx(1100.0 * 16e-6 / 6, rel=1e-2)
        assert np.isfinite(x["wall_shear_rate_mean_1_s"])
    h0 = 16e-6 / min(o.resolutions)
    X = built[0].structures.X[built[0].structures.slice(
        built[0].structures.structures.index(built[0].cells))]
    assert X[:, 1].min() >= h0 * (1 - 1e-9) and X[:, 1].max() <= 16e-6 - h0 * (1 - 1e-9)
    assert r["red_cells"] == len(cells)


def test_the_coarsest_grid_within_half_a_micron_of_the_finest():
    rows = [{"n_across": 100, "cfl_membrane_mean_um": 3.0},
            {"n_across": 150, "cfl_membrane_mean_um": 2.4},
            {"n_across": 200, "cfl_membrane_mean_um": 2.7}]
    assert cf.coarsest_within(rows) == 100
    rows[0]["cfl_membrane_mean_um"] = 3.3
    assert cf.coarsest_within(rows) == 150
    assert cf.coarsest_within(rows, tolerance=0.01) == 200
    # the flow: relative to the finest run's mean velocity
    for r, v in zip(rows, (0.73e-3, 2.9e-3, 3.1e-3)):
        r["mean_velocity_m_s"] = v
    assert cf.coarsest_within(rows, "mean_velocity_m_s", 0.1, relative=True) == 150
    assert cf.coarsest_within(rows, "mean_velocity_m_s", 0.05, relative=True) == 200
    del rows[0]["mean_velocity_m_s"]                 # a row kept before the flow was recorded
    assert cf.coarsest_within(rows, "mean_velocity_m_s", 0.1, relative=True) is None


def test_the_figure_draws_the_recorded_wall_shear_rate(tmp_path, saved_axes):
    """Rows that recorded the flow get a third panel, the mean velocity in mm/s, and a fourth
    whose curves are the mean of both walls' wall shear rates, sample by sample; older rows
    without them keep the two-panel figure."""
    from validation.plots import plot_cell_free_layer
    t = [0.0, 1e-3, 2e-3]
    g = [[1100.0, 1000.0], [900.0, 700.0], [600.0, 500.0]]
    run = {"n_across": 100, "h_m": 5e-7, "cfl_membrane_mean_um": 1.5, "cfl_centres_mean_um": 3.0,
           "series": {"t_s": t, "cfl_um": [[1.0, 1.0, 2.0, 2.0]] * 3, "wall_shear_rate_1_s": g,
                      "mean_velocity_m_s": [9e-3, 3e-3, 1e-3]}}
    result = {"runs": [run], "window_s": [1e-3, 2e-3], "solver": "lbm", "hematocrit": 0.4,
              "red_cells": 70, "preset": "reduced"}
    seen = saved_axes
    plot_cell_free_layer(result, tmp_path / "a.png")
    assert len(seen["axes"]) == 4
    assert np.allclose(seen["axes"][2].lines[0].get_ydata(), [9.0, 3.0, 1.0], rtol=1e-12)
    y = seen["axes"][3].lines[0].get_ydata()
    assert np.allclose(y, [1050.0, 800.0, 550.0], rtol=1e-12)
    del run["series"]["wall_shear_rate_1_s"]
    plot_cell_free_layer(result, tmp_path / "b.png")
    assert len(seen["axes"]) == 2
    assert (tmp_path / "a.png").stat().st_size > 0 and (tmp_path / "b.png").stat().st_size > 0
