"""The single-cell cases on reduced set-ups: a stiff capsule's rotation per delta kernel (the
kernel-mobility measure), and (slow) one red cell tank-treading at 1200 1/s and tumbling at a high
bending modulus and a low shear rate, on both solvers, with bounds measured on these set-ups."""
import math
import warnings

import numpy as np
import pytest

from ibframe.delta import DELTA_KERNELS
from ibframe.scene import load_scene
from ibframe.simulation import build
from validation.cases import kernel_mobility as km
from validation.cases import rbc_regimes
from validation.cases import rbc_shear as rs


@pytest.mark.parametrize("kernel", sorted(DELTA_KERNELS))
def test_a_stiff_circle_rotates_at_half_the_shear_rate_where_the_kernel_allows(kernel,
                                                                               monkeypatch):
    """A circular capsule at 100x the seed's platelet moduli (S = 10 dyn/cm) in 1200 1/s shear,
    LBM, h = 0.25 um, after the spin-up, over a strain of 0.5: a rigid circle turns at gamma/2.
    The kernels with the first-moment condition (peskin4, roma3) give 0.987 and 0.986 of it
    (measured 2026-12-18; bound: within 3 %); the seed's cosine4, which lacks it, holds the body
    at 0.013 (bound: below 0.1), the grid-locking ``ibframe validate kernel-mobility`` shows
    from 100x on (and the warning before such a run says)."""
    monkeypatch.setattr(km, "STRAIN", 0.5)
    dt = km.stable_dt("lbm", 100.0, "circle", kernel)
    raw = km.mobility_scene("lbm", kernel, "circle", 100.0, 0.0, "shear", dt)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim = build(load_scene(raw))
    m = km.measure(sim, "circle", "shear")
    if DELTA_KERNELS[kernel].first_moment_error < 1e-6:
        assert m["ratio"] == pytest.approx(1.0, abs=0.03)
    else:
        assert abs(m["ratio"]) < 0.1
    assert m["max_strain"] < 0.01


def test_cosine4_warns_before_a_run_with_stiff_cells():
    """The warning names the cells whose stiffness is at or above the measured locking
    threshold (2e-3 N/m) when the kernel lacks the first-moment condition, and only then."""
    raw = km.mobility_scene("lbm", "cosine4", "circle", 100.0, 0.0, "shear", 1e-8)
    with pytest.warns(Warning, match=r"cells\[0\]: membranes this stiff .* held back by "
                                     r"ib.delta = 'cosine4'"):
        build(load_scene(raw))
    for kernel, factor in (("peskin4", 100.0), ("cosine4", 1.0)):
        raw = km.mobility_scene("lbm", kernel, "circle", factor, 0.0, "shear", 1e-8)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            build(load_scene(raw))
        assert not any("held back" in str(w.message) for w in caught), kernel


#: the reduced tank-treading set-up: 26 points along the axis (h = 0.31 um), walls 2.5
#: diameters apart, K = 0.8 dyn/cm (K/G = 133), 1200 1/s, 40 ms, peskin4. (At 24 points the
#: LBM's cell tumbles, at 25 and 26 it tank-treads: measured 2026-12-18; 30 points cost 2x.)
REDUCED = dict(points=26, confinement=2.5)
REDUCED_TT = dict(REDUCED, t_end=0.04, area_modulus=0.8)


@pytest.mark.slow
@pytest.mark.parametrize("solver", ["lbm", "fftns"])
def test_reduced_red_cell_tank_treads_at_1200(solver):
    """Measured 2026-12-18 on the reduced set-up: LBM tank-treading, inclination 13.0 deg,
    axis ratio 3.63 (extents), period 27.3 ms, area drift 0.12 %, perimeter drift 0.12 %; FFT
    tank-treading, 11.4 deg, 4.03, 27.6 ms, area drift 2.5 % (the FFT solver's IB leak at its
    larger dt, 5.0e-7 s against the LBM's 9.3e-8), perimeter drift 0.14 %. (At 30 points:
    13.5 and 12.2 deg, 3.77 and 4.19, 26.8 and 28.0 ms.) Bounds: tank-treading, inclination
    8-20 deg, axis ratio 3-5, period 20-35 ms, area drift below 0.5 % (LBM) and 4 % (FFT),
    perimeter drift below 1 %."""
    r = rs.run(rs.Options(solver=solver, **REDUCED_TT))
    assert r["regime"] == "tank-treading"
    assert 8 < r["inclination_deg"] < 20
    assert 3 < r["axis_ratio"] < 5
    assert 0.020 < r["tank_treading_period_s"] < 0.035
    assert r["area_drift"] < {"lbm": 0.005, "fftns": 0.04}[solver]
    assert r["perimeter_drift"] < 0.01


@pytest.mark.slow
@pytest.mark.parametrize("solver", ["lbm", "fftns"])
def test_reduced_red_cell_tumbles_when_stiff_in_bending_at_low_shear(solver):
    """E_B = 1e-10 dyn cm (50x the seed's) at 300 1/s, K = 0.2 dyn/cm, started at 45 deg, strain
    12, the reduced grid: the axis turns clockwise through more than 90 deg (tumbling;
    measured 2026-12-18: LBM 204 deg, area drift 0.04 %; FFT 206 deg, area drift 0.76 %); area
    drift below 2.5 %."""
    o = rs.Options(solver=solver, t_end=12 / 300, shear_rate=300, area_modulus=0.2,
                   bending_modulus=1e-10, angle_deg=45, **REDUCED)
    r = rs.run(o)
    series = {k: np.asarray(v) for k, v in r["series"].items()}
    c = rbc_regimes.classify(series)
    assert c["regime"] == "tumbling" and r["regime"] == "tumbling"
    assert c["turned_deg"] > 90
    assert r["area_drift"] < 0.025
