"""How a single cell's time series are read (validation.cases._cell_motion), on series whose
answer is known by construction, and the rigid-ellipse (Jeffery) angle against a numerical
integration of its ODE."""
import math

import numpy as np
import pytest

from validation.cases import _cell_motion as cm
from validation.cases import rbc_regimes
from validation.cases.kernel_mobility import jeffery_angle


def _series(t, theta, marker, area=None, perimeter=None):
    n = len(t)
    wrap = (theta + math.pi / 2) % math.pi - math.pi / 2      # an axis: (-pi/2, pi/2]
    return {"t": t, "inclination": wrap, "marker_angle": (marker + math.pi) % (2 * math.pi)
            - math.pi, "axis_ratio": 4 + 0.5 * np.sin(2 * math.pi * t / 0.01),
            "axis_ratio_moments": np.full(n, 3.0),
            "area": np.ones(n) if area is None else area,
            "perimeter": np.ones(n) if perimeter is None else perimeter}


def test_tank_treading_series_give_the_period_and_the_whole_period_mean():
    """A membrane going round once every T = 10 ms (the marker's phase about the axis falling
    at 2 pi / T) on an axis swinging as 17 deg + 4 deg sin(2 pi t / T + 0.3): tank-treading, the
    period to 1e-4 (linear interpolation of 200 samples per period), the inclination's mean
    over the whole periods to 0.01 deg (a window that is not whole periods would be off by up
    to 4 deg / pi), the swing 8 deg, the axis ratio's whole-period mean 4."""
    T = 0.01
    t = np.linspace(0, 5.3 * T, 1061)
    theta = np.radians(17 + 4 * np.sin(2 * math.pi * t / T + 0.3))
    psi = -2 * math.pi * t / T + 0.7
    a = cm.analyse(_series(t, theta, theta + psi))
    assert a["regime"] == "tank-treading"
    assert a["tank_treading_period_s"] == pytest.approx(T, rel=1e-4)
    assert a["periods_averaged"] == 3      # those after the first quarter (the transient)
    assert a["inclination_deg"] == pytest.approx(17.0, abs=0.01)
    assert a["swing_deg"] == pytest.approx(8.0, abs=0.01)
    assert a["axis_ratio"] == pytest.approx(4.0, abs=1e-3)
    assert a["tumbling_period_s"] is None
    # each averaged period on its own: length T, axis ratio 4, inclination 17 deg
    pp = a["per_period"]
    assert len(pp["period_s"]) == len(pp["inclination_deg"]) == 3
    assert pp["period_s"] == pytest.approx([T] * 3, rel=1e-3)
    assert pp["inclination_deg"] == pytest.approx([17.0] * 3, abs=0.01)
    assert pp["axis_ratio"] == pytest.approx([4.0] * 3, abs=1e-3)


def test_tumbling_series_give_the_half_turn_period():
    """An axis turning clockwise at a non-uniform Jeffery-like rate, a half-turn every 6 ms:
    tumbling, the half-turn period to 1e-4, no inclination."""
    T = 0.006
    t = np.linspace(0, 4.2 * T, 2000)
    phi = -math.pi * t / T
    theta = np.arctan2(0.3 * np.sin(phi), np.cos(phi))
    theta = np.unwrap(2 * theta) / 2
    a = cm.analyse(_series(t, theta, theta + 0.2))
    assert a["regime"] == "tumbling"
    assert a["tumbling_period_s"] == pytest.approx(T, rel=1e-4)
    assert a["inclination_deg"] is None and a["tank_treading_period_s"] is None


def test_short_series_are_undetermined_and_drifts_are_the_largest():
    """Less than one revolution and less than a quarter-turn: undetermined. The drifts are the
    largest |A/A0 - 1| and |P/P0 - 1| over the run."""
    t = np.linspace(0, 1e-3, 50)
    area = 1 + 0.01 * np.sin(t / 1e-3 * 3)
    per = 1 - 0.002 * t / 1e-3
    a = cm.analyse(_series(t, np.full(50, 0.3), 0.3 - t / 1e-3, area, per))
    assert a["regime"] == "undetermined"
    assert a["area_drift"] == pytest.approx(np.max(np.abs(area - 1)), rel=1e-12)
    assert a["perimeter_drift"] == pytest.approx(0.002, rel=1e-9)


def test_regime_classification_of_the_map():
    """rbc-regimes: a 100 deg clockwise turn is tumbling, a marker half-way round on a steady
    axis tank-treading, a quarter of the way undetermined."""
    t = np.linspace(0, 1, 200)
    s = _series(t, np.radians(45 - 100 * t), np.zeros(200))
    assert rbc_regimes.classify(s)["regime"] == "tumbling"
    s = _series(t, np.full(200, 0.3), 0.3 - 1.05 * math.pi * t)
    assert rbc_regimes.classify(s)["regime"] == "tank-treading"
    s = _series(t, np.full(200, 0.3), 0.3 - 0.5 * math.pi * t)
    c = rbc_regimes.classify(s)
    assert c["regime"] == "undetermined" and c["phase_turns"] == pytest.approx(0.25, rel=1e-9)


@pytest.mark.parametrize("theta0", [0.0, 0.4, -1.2])
def test_jeffery_angle_matches_its_ode(theta0):
    """2D Jeffery orbit d theta / dt = -g (a^2 sin^2 + b^2 cos^2) / (a^2 + b^2), integrated by
    scipy to 1e-10, against the closed form over 1.5 periods (unwrapped), to 1e-7 rad."""
    from scipy.integrate import solve_ivp
    a, b, g = 1.5, 0.75, 1200.0
    T = 2 * math.pi * (a * a + b * b) / (a * b * g)
    ts = np.linspace(0, 1.5 * T, 40)
    sol = solve_ivp(lambda t, th: -g * (a * a * np.sin(th) ** 2 + b * b * np.cos(th) ** 2)
                    / (a * a + b * b), (0, ts[-1]), [theta0], t_eval=ts, rtol=1e-11,
                    atol=1e-12)
    closed = [jeffery_angle(theta0, t, a, b, g) for t in ts]
    assert np.max(np.abs(np.asarray(closed) - sol.y[0])) < 1e-7


def test_the_stiffness_figure_draws_each_periods_scatter_and_the_series(tmp_path, saved_axes):
    """plot_rbc_stiffness: a run with per-period means gets error bars of their standard
    deviation (inclination 10 and 12 deg: 1.414 deg), and runs carrying their series get a sixth
    panel, the inclination in degrees against t in ms (unwrapped); without series, five."""
    from validation.plots import plot_rbc_stiffness

    def run(K, series):
        r = {"K_over_G": K / 0.006, "inclination_deg": 11.0, "axis_ratio": 4.0,
             "tank_treading_period_s": 0.03, "perimeter_drift": 1e-3, "dt_s": 1e-8,
             "per_period": {"inclination_deg": [10.0, 12.0], "axis_ratio": [4.0, 4.0],
                            "period_s": [0.03, 0.03]}}
        if series:
            r["series"] = {"t": [0.0, 1e-3, 2e-3], "inclination": [0.1, 0.2, 0.3]}
        return r
    result = {"runs": [run(4.0, True), run(20.0, True)], "solver": "lbm", "points": 26,
              "shear_rate_1_s": 1200.0}
    seen = saved_axes
    plot_rbc_stiffness(result, tmp_path / "a.png")
    axs = seen["axes"]
    assert len(axs) == 6
    bars = axs[0].collections[-1].get_segments()[0]        # first run's error bar
    assert abs(bars[1][1] - bars[0][1]) == pytest.approx(2 * math.sqrt(2), rel=1e-9)
    assert np.allclose(axs[5].lines[0].get_xdata(), [0.0, 1.0, 2.0])
    assert np.allclose(axs[5].lines[0].get_ydata(), np.degrees([0.1, 0.2, 0.3]))
    for r in result["runs"]:
        del r["series"]
    plot_rbc_stiffness(result, tmp_path / "b.png")
    assert len(seen["axes"]) == 5


def test_a_tumble_without_a_whole_half_turn_is_described_not_crashed_on():
    """A run whose axis turned past 90 deg but not 180 after the transient (a tumbling regime,
    no period: seen at 26 points, K = 20, 200 ms) gets a line that says so and gives the turn."""
    from validation.cases import rbc_shear
    line = rbc_shear.describe({"regime": "tumbling", "tumbling_period_s": None,
                               "turned_deg": 176.5, "axis_ratio": 2.09, "periods_averaged": 0})
    assert line.startswith("tumbling (the axis turned 176 deg") or \
        line.startswith("tumbling (the axis turned 177 deg")
    assert "axis ratio 2.09" in line


def test_a_flip_during_the_transient_then_tank_treading_is_tank_treading():
    """The axis turns clockwise through 160 deg in the first 10 % of the run (the start-up
    transient), then swings about -140 deg while the marker goes round every 10 ms: the regime
    is read after the transient, so tank-treading, its inclination the whole-period mean written
    in (-90, 90] (40 deg) and period 10 ms; the whole run's turn is still reported (160 deg)."""
    T = 0.01
    t = np.linspace(0, 6 * T, 1201)
    flip = np.clip(t / (0.6 * T), 0, 1)                  # 20 deg -> -140 deg (= 40 deg)
    theta = np.radians(20 - 160 * flip + 4 * np.sin(2 * math.pi * t / T) * (t > 0.6 * T))
    psi = -2 * math.pi * t / T
    a = cm.analyse(_series(t, theta, theta + psi))
    assert a["regime"] == "tank-treading"
    assert a["turned_deg"] == pytest.approx(160.0, abs=4.5)
    assert a["tank_treading_period_s"] == pytest.approx(T, rel=1e-3)
    # the mean axis, -140 deg, is the axis at 40 deg: reported in (-90, 90]
    assert a["inclination_deg"] == pytest.approx(40.0, abs=0.05)
    assert a["per_period"]["inclination_deg"] == pytest.approx([40.0] * 4, abs=0.05)
