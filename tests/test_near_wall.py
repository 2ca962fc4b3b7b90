"""The near-wall case (validation.cases.near_wall) on a coarse grid: a platelet far from the
wall moves with the undisturbed shear flow and turns at the rigid rate; one released 0.5 um
(1 h) from the wall lags the flow, on both solvers."""
import pytest

from ibframe.registry import available_solvers
from validation.cases import near_wall


@pytest.fixture(scope="module")
def result():
    """32 across the 16 um channel (h = 0.5 um), strain 2 at 1100 1/s, gaps 0.5 and 5 um: 4 runs,
    about 12 s. Measured (2026-12-23): far (gap 5 um) u / (gamma y) 0.973 (LBM) / 0.956 (FFT),
    rotation / (-gamma/2) 1.03 / 1.09; near (0.5 um) u / (gamma y) 0.34 / 0.13."""
    o = near_wall.Options(gaps=(0.5, 5.0), resolutions=(32,), strain=2.0, threads=1)
    return near_wall.run(o)


def _run(result, solver, gap):
    return next(r for r in result["runs"] if r["solver"] == solver and r["gap_um"] == gap)


@pytest.mark.parametrize("solver", available_solvers())
def test_far_from_the_wall_the_platelet_moves_with_the_flow(result, solver):
    far = _run(result, solver, 5.0)
    assert 0.92 < far["velocity_over_shear"] < 1.02
    assert 0.95 < far["rotation_over_rigid"] < 1.15
    assert abs(far["area_drift"]) < 0.02


@pytest.mark.parametrize("solver", available_solvers())
def test_near_the_wall_the_platelet_lags_the_flow(result, solver):
    near, far = _run(result, solver, 0.5), _run(result, solver, 5.0)
    assert near["velocity_over_shear"] < 0.5 < far["velocity_over_shear"]
    assert near["rotation_over_rigid"] < far["rotation_over_rigid"]


def test_differences_are_the_runs_own(result):
    (d,) = [x for x in result["differences"] if x["gap_um"] == 5.0]
    a, b = _run(result, "fftns", 5.0), _run(result, "lbm", 5.0)
    assert d["velocity_relative_difference"] == pytest.approx(
        a["velocity_m_s"] / b["velocity_m_s"] - 1, rel=1e-12)


def test_the_verdict_reads_the_finest_grid_against_the_stated_bounds():
    """Rotation and drift within near_wall.ALIKE at every gap of the finest grid; translation
    alike from the smallest gap beyond which every gap is within 5 %."""
    def d(n, gap, vel, rot, drift):
        return {"solver": "fftns", "against": "lbm", "n_across": n, "gap_um": gap,
                "velocity_relative_difference": vel, "rotation_relative_difference": rot,
                "drift_difference_m": drift}
    r = {"differences": [d(32, 0.5, -0.6, -0.4, 1e-7), d(64, 0.5, -0.08, 0.003, 1e-8),
                         d(64, 1.0, -0.04, 0.005, -2e-8), d(64, 5.0, -0.01, 0.004, 0.0)]}
    (line,) = near_wall.verdict(r)
    assert line == ("fftns against lbm at 64 across: rotation within 0.5% (alike), lateral drift "
                    "within 0.020 um (alike), translation within 5% from a gap of 1 um")
    r["differences"][2]["rotation_relative_difference"] = 0.06
    assert "rotation within 6.0% (NOT alike)" in near_wall.verdict(r)[0]
    r["kind"] = "rbc"
    assert "rotation not compared (the membrane tank-treads)" in near_wall.verdict(r)[0]
