"""Analytic channel flows at three resolutions: the observed order of convergence is asserted."""
import pytest

from validation.cases import couette, poiseuille, taylor_green


def test_poiseuille_bgk_second_order_at_seed_tau():
    # BGK at tau = 4.03 (the seed's): the halfway bounce-back wall error is large but O(h^2)
    r = poiseuille.measure(poiseuille.Options(resolutions=(8, 16, 32), tau=4.03, collision="bgk"))
    assert r.errors[0] > 1e-3          # large at the seed's tau (REFERENCES.md)
    assert r.observed_order >= 1.8
    assert all(o >= 1.8 for o in r.pairwise_orders)


def test_poiseuille_trt_magic_is_exact_at_seed_tau():
    r = poiseuille.measure(poiseuille.Options(resolutions=(8, 16, 32), tau=4.03, collision="trt"))
    assert max(r.errors) < 1e-9


@pytest.mark.parametrize("collision", ["bgk", "trt"])
def test_couette_startup_second_order(collision):
    r = couette.measure(couette.Options(resolutions=(8, 16, 32), tau=1.0, collision=collision))
    assert r.observed_order >= 1.8


def test_taylor_green_lbm_spatial_order_and_viscosity():
    r = taylor_green.run(taylor_green.Options(solver="lbm", resolutions=(16, 32, 64), tau=0.8))
    # measured: errors 2.1e-2, 5.5e-3, 1.4e-3; order 1.95; viscosity error 0.13 % at 64^2
    assert 1.8 <= r["observed_order"] <= 2.2
    assert r["nu_relative_error"][-1] < 0.01 and r["nu_relative_error"][-2] < 0.01


def test_taylor_green_fftns_temporal_and_spatial_order():
    r = taylor_green.run(taylor_green.Options(solver="fftns", resolutions=(16, 32), temporal_n=16,
                                              temporal_steps=(8, 16, 32)))
    # measured: temporal order 2.000 (Peskin's two-stage scheme + Crank-Nicolson), spatial 1.97
    assert 1.9 <= r["temporal_order"] <= 2.1
    assert 1.8 <= r["observed_order"] <= 2.2
    assert r["nu_relative_error"][-1] < 0.01
