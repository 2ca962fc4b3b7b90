"""Membrane mechanics: forces are the exact negative gradient of the discrete energy, and obey
the invariants of an isolated elastic body."""
import math

import numpy as np
import pytest

from structures import _kernels
from structures.membrane import (PLATELET_DEFAULTS, RBC_DEFAULTS, TENSION_LAWS, CellParams,
                                 MembraneSet)
from structures.shapes import biconcave_curve, perimeter, rest_shape, self_intersects, signed_area

H = 1.0 / 7.0 * 1e-6  # the seed's lattice spacing [m]
LX = 100e-6


def cells(deform=0.0, seed=0):
    """One seed RBC and one platelet (and an ellipse), randomly deformed."""
    cs = [CellParams(kind="rbc", center=(20e-6, 25e-6), angle=0.3, spacing=H / 2, **RBC_DEFAULTS),
          CellParams(kind="platelet", center=(40e-6, 10e-6), spacing=H / 2, **PLATELET_DEFAULTS),
          CellParams(kind="ellipse", center=(99e-6, 30e-6), axes=(3e-6, 1.5e-6), spacing=H / 2,
                     tension_law="skalak", shear_modulus=6e-6, area_modulus=1e-4,
                     bending_modulus=2e-19)]
    m = MembraneSet(cs, LX)
    rng = np.random.default_rng(seed)
    X = m.initial_positions() + deform * H * rng.normal(size=(m.n_markers, 2))
    X[:, 0] = np.mod(X[:, 0], LX)
    return m, X


def test_rbc_rest_shape_matches_the_seed_outline():
    x, y = biconcave_curve(8e-6)
    P = np.stack([x, y], axis=1)
    assert signed_area(P) * 1e12 == pytest.approx(14.26, abs=0.01) or \
        -signed_area(P) * 1e12 == pytest.approx(14.26, abs=0.01)
    assert perimeter(P) * 1e6 == pytest.approx(19.72, abs=0.01)
    R = rest_shape("rbc", H / 2)
    assert np.max(np.hypot(*(np.roll(R, -1, 0) - R).T)) <= H / 2 * (1 + 1e-9)
    assert signed_area(R) > 0 and not self_intersects(R)


def test_rest_shape_is_force_free():
    m, X = cells(0.0)
    F = m.forces(X)
    # the tension of a stretch of 1e-11 in the stiffest cell (Skalak, T ~ 2 (G + 2K) (lambda-1));
    # measured 1.6e-13 N/m: round-off of positions ~2e-5 m over edges of 7e-8 m
    assert np.max(np.abs(F)) < 1e-11 * 2 * (RBC_DEFAULTS["shear_modulus"]
                                            + 2 * RBC_DEFAULTS["area_modulus"])


@pytest.mark.parametrize("which", [*TENSION_LAWS, "bending"])
def test_forces_are_minus_the_energy_gradient(which):
    """Each tension law alone (every marker on that law's kernel branch, bending off), and
    bending alone (tensions off)."""
    m, X = cells(0.05, seed=1)
    if which == "bending":
        m.c1[:] = 0.0
        m.c2[:] = 0.0
    else:
        m.EB[:] = 0.0
        m.law[:] = TENSION_LAWS[which].code
    F = m.forces(X).copy()
    rng = np.random.default_rng(2)
    idx = rng.choice(m.n_markers, 25, replace=False)
    eps = 1e-6 * H
    for k in idx:
        for c in range(2):
            Xp, Xm = X.copy(), X.copy()
            Xp[k, c] += eps
            Xm[k, c] -= eps
            g = (m.energy(Xp) - m.energy(Xm)) / (2 * eps)
            assert -g == pytest.approx(F[k, c], rel=1e-5, abs=1e-7 * np.max(np.abs(F)))


def test_numba_forces_match_numpy_reference():
    m, X = cells(0.1, seed=3)
    F = m.forces(X).copy()
    R = _kernels.membrane_forces_reference(X, *m._args())
    np.testing.assert_allclose(F, R, rtol=1e-10, atol=1e-12 * np.max(np.abs(R)))


def test_net_force_and_torque_vanish():
    m, X = cells(0.1, seed=4)
    F = m.forces(X)
    for i in range(len(m.cells)):
        sl = m.cell_slice(i)
        Y = m.unwrapped(X, i)
        f = F[sl]
        scale = np.sum(np.abs(f))
        assert np.all(np.abs(f.sum(axis=0)) < 1e-12 * scale)
        r = Y - Y.mean(axis=0)
        torque = np.sum(r[:, 0] * f[:, 1] - r[:, 1] * f[:, 0])
        assert abs(torque) < 1e-12 * scale * 8e-6


def test_translation_and_rotation_invariance():
    m, X = cells(0.1, seed=5)
    F = m.forces(X).copy()
    E = m.energy(X)
    # a whole-cell translation, including across the periodic boundary in x
    Xt = X + np.array([37.3e-6, 1.1e-6])
    Xt[:, 0] = np.mod(Xt[:, 0], LX)
    np.testing.assert_allclose(m.forces(Xt), F, rtol=1e-8, atol=1e-10 * np.abs(F).max())
    assert m.energy(Xt) == pytest.approx(E, rel=1e-9)
    # rotate each cell about its own centre: forces rotate with it
    a = 0.7
    Rm = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    Xr = X.copy()
    for i in range(len(m.cells)):
        sl = m.cell_slice(i)
        Y = m.unwrapped(X, i)
        c = Y.mean(axis=0)
        Xr[sl] = (Y - c) @ Rm.T + c
    Xr[:, 0] = np.mod(Xr[:, 0], LX)
    np.testing.assert_allclose(m.forces(Xr), F @ Rm.T, rtol=1e-8, atol=1e-9 * np.abs(F).max())
    assert m.energy(Xr) == pytest.approx(E, rel=1e-9)


def test_diagnostics_of_an_ellipse():
    a, b, ang = 3e-6, 1.5e-6, 0.4
    c = CellParams(kind="ellipse", center=(99.5e-6, 20e-6), axes=(a, b), angle=ang, spacing=H / 2,
                   stiffness=1e-4, bending_modulus=2e-18)
    m = MembraneSet([c], LX)
    d = m.diagnostics(m.initial_positions())
    assert d["area"][0] == pytest.approx(math.pi * a * b, rel=1e-4)
    assert d["axis_ratio"][0] == pytest.approx(2.0, rel=1e-3)
    assert d["inclination"][0] == pytest.approx(ang, abs=1e-3)
    np.testing.assert_allclose(d["centroid"][0], (99.5e-6, 20e-6), atol=1e-10)
    assert d["max_stretch"][0] == pytest.approx(1.0, abs=1e-12)


def test_areas_match_the_diagnostics_for_wide_cells_in_a_small_box():
    # a 5.2 um wide ellipse in a 10 um periodic box (wider than half the box), across x = 0
    c = CellParams(kind="ellipse", center=(0.5e-6, 5e-6), axes=(2.6e-6, 1.4e-6), spacing=H * 2,
                   stiffness=1e-4, bending_modulus=2e-18)
    m = MembraneSet([c, CellParams(kind="platelet", center=(5e-6, 5e-6), spacing=H * 2,
                                   stiffness=1e-4, bending_modulus=2e-18)], 10e-6)
    X = m.initial_positions()
    np.testing.assert_allclose(m.areas(X), m.diagnostics(X)["area"], rtol=1e-12)
    assert m.areas(X)[0] == pytest.approx(math.pi * 2.6e-6 * 1.4e-6, rel=2e-3)


def test_libm_free_atan2_matches_numpy():
    """The turning angle's atan2 (structures._kernels._atan2, written so that the force loop
    vectorises) agrees with numpy.arctan2 to a few ulp over all quadrants and 25 decades."""
    import numba as nb

    @nb.njit(**{k: v for k, v in _kernels._JIT.items() if k != "cache"})  # the kernels' flags
    def run(y, x, out):
        for k in range(y.shape[0]):
            out[k] = _kernels._atan2(y[k], x[k])

    rng = np.random.default_rng(7)
    th = rng.uniform(-math.pi, math.pi, 200_000)
    r = np.exp(rng.uniform(-30, 25, th.size))
    x, y = r * np.cos(th), r * np.sin(th)
    x[:6] = [1.0, -1.0, 0.0, 0.0, -2.0, 3.0]
    y[:6] = [0.0, 0.0, 1.0, -1.0, 1e-300, -1e-300]
    out = np.empty_like(x)
    run(y, x, out)
    ref = np.arctan2(y, x)
    ulp = np.abs(out - ref) / np.spacing(np.maximum(np.abs(ref), 1e-300))
    assert np.max(ulp) <= 4.0          # measured: 3 (2e6 samples)
    assert out[1] == pytest.approx(math.pi, abs=1e-15)


def test_ellipse_relaxation_case_conserves_area_and_relaxes():
    """``ibframe validate ellipse-relaxation`` on small grids: the enclosed area is conserved
    (incompressible fluid, to the IB leak and the LBM's compressibility) and the axis ratio of
    the prestretched membrane falls monotonically toward 1, for both schemes. (That it reaches 1
    is the validation run's job: 3 ms, README.)"""
    from validation.cases import ellipse_relaxation as E
    res = E.run(E.Options(solver="lbm", resolutions=(20, 40), t_end=4e-4))
    for scheme, r in res["schemes"].items():
        for drift, hist, err in zip(r["area_drift_per_s"], r["axis_ratio_history"],
                                    r["radius_error"]):
            assert abs(drift) * 4e-4 < 5e-4, scheme            # area change < 0.05 %
            assert err < 5e-4
            ratios = [a for _, a in hist]
            assert ratios[0] == pytest.approx(2.6 / 1.4, rel=0.02)
            assert all(b < a or b < 1.001 for a, b in zip(ratios, ratios[1:])), (scheme, ratios)
        assert max(r["final_axis_ratio"]) < 1.2, scheme         # from 1.86


def test_guard_areas_and_stretch_match_numpy():
    """The blow-up guard's numba pass (areas and edge stretches, structures._kernels.
    areas_and_stretch) against the plain-numpy references, on deformed cells of which one
    straddles the periodic x boundary, and in a box narrower than twice a cell."""
    for m, X in [cells(0.3, seed=4),
                 (lambda mm: (mm, mm.initial_positions()))(MembraneSet(
                     [CellParams(kind="ellipse", center=(0.5e-6, 5e-6), axes=(2.6e-6, 1.4e-6),
                                 spacing=H * 2, stiffness=1e-4, bending_modulus=2e-18)], 10e-6))]:
        area, lam = m.areas_and_stretch(X)
        ref_a = _kernels.areas_reference(X, m.nxt, m.offsets, m.Lx)
        ref_l = _kernels.edge_stretch_reference(X, m.nxt, m.L0, m.Lx)
        np.testing.assert_allclose(area, ref_a, rtol=1e-12)
        np.testing.assert_allclose(lam, ref_l, rtol=1e-14)
        assert np.array_equal(m.areas(X), area) and np.array_equal(m.edge_stretch(X), lam)
    assert np.any(X[:, 0] < 1e-6)      # the second set straddles x = 0


def test_presets_are_the_scene_words_and_the_reduced_one_differs_only_in_k():
    """structures.membrane.RBC_PRESETS holds exactly the names a scene's cells[i].preset and
    packing.preset accept; 'seed' is Table I; 'reduced' changes K alone. A scene cell with
    preset = 'reduced' gets its K, a modulus given beside the preset wins, and packing passes
    its preset to every red cell it places."""
    import typing

    import ibframe
    from ibframe.scene import Cell, Packing
    from structures.membrane import RBC_PRESETS
    words = set(typing.get_args(typing.get_args(typing.get_type_hints(Cell)["preset"])[0]))
    assert words == set(RBC_PRESETS) == set(typing.get_args(typing.get_type_hints(Packing)["preset"]))
    assert RBC_PRESETS["seed"] == RBC_DEFAULTS
    diff = {k for k in RBC_DEFAULTS if RBC_PRESETS["reduced"][k] != RBC_DEFAULTS[k]}
    assert diff == {"area_modulus"} and RBC_PRESETS["reduced"]["area_modulus"] < 5e2 * 1e-3
    raw = {"name": "p", "domain": {"length": "20 um", "width": "20 um", "h": "0.25 um"},
           "fluid": {"viscosity": "1.2 cP"},
           "flow": {"drive": "couette", "top_wall_velocity": "1 mm/s"},
           "time": {"dt": "1e-8 s", "duration": "1e-7 s"},
           "cells": [{"kind": "rbc", "center": ["10 um", "10 um"], "preset": "reduced"},
                     {"kind": "rbc", "center": ["10 um", "4 um"], "preset": "reduced",
                      "area_modulus": "7 dyn/cm"}],
           "packing": {"hematocrit": 0.05, "preset": "reduced"}}
    sim = ibframe.build(ibframe.load_scene(raw))
    K = [c.area_modulus for c in sim.cells.cells if c.kind == "rbc"]
    assert K[0] == RBC_PRESETS["reduced"]["area_modulus"] and K[1] == pytest.approx(7e-3)
    assert len(K) > 2 and all(k == RBC_PRESETS["reduced"]["area_modulus"] for k in K[2:])


def wall_cells(d0=0.3e-6, width=20e-6):
    """A platelet touching each wall of a 20 um channel (markers inside the range d0 of both
    walls, some nearly on them), with the walls' repulsion on."""
    cs = [CellParams(kind="platelet", center=(10e-6, 1.05e-6), spacing=H / 2, **PLATELET_DEFAULTS),
          CellParams(kind="platelet", center=(30e-6, width - 1.1e-6), spacing=H / 2,
                     **PLATELET_DEFAULTS)]
    m = MembraneSet(cs, LX, wall_repulsion=(d0, 2e9, width))
    X = m.initial_positions() + 0.02 * H * np.random.default_rng(4).normal(size=(m.n_markers, 2))
    return m, X


def test_wall_repulsion_is_the_analytic_push_and_matches_numpy():
    """Each marker within d0 of a wall gets kappa ell_k (d0 - d) away from it, the rest nothing:
    the kernel's force (membrane forces subtracted) against the closed form and the numpy
    reference, to round-off."""
    m, X = wall_cells()
    d0, kappa, width = m.wall_repulsion
    F = m.forces(X).copy()
    m.wall_repulsion = None
    Fm = m.forces(X).copy()
    m.wall_repulsion = (d0, kappa, width)
    y = X[:, 1]
    expect = kappa * m.ell * (np.clip(d0 - y, 0, None) - np.clip(d0 - (width - y), 0, None))
    assert np.count_nonzero(y < d0) >= 3 and np.count_nonzero(width - y < d0) >= 3
    scale = np.max(np.abs(expect))
    np.testing.assert_allclose((F - Fm)[:, 1], expect, rtol=0, atol=1e-12 * scale + 1e-12 * np.max(np.abs(Fm)))
    assert np.all((F - Fm)[:, 0] == 0)
    R = _kernels.wall_repulsion_reference(X, m._w_rep, d0, width)
    np.testing.assert_allclose(R[:, 1], expect, rtol=1e-13, atol=1e-15 * scale)


def test_wall_repulsion_is_minus_its_energy_gradient():
    """The membranes' forces with the repulsion on are the negative gradient of the energy
    with it (central differences at markers inside and outside the range)."""
    m, X = wall_cells()
    F = m.forces(X).copy()
    near = np.flatnonzero(np.minimum(X[:, 1], m.wall_repulsion[2] - X[:, 1]) < m.wall_repulsion[0])
    idx = np.concatenate([near[:10], [0, m.n_markers // 3]])
    eps = 1e-6 * H
    for k in idx:
        Xp, Xm = X.copy(), X.copy()
        Xp[k, 1] += eps
        Xm[k, 1] -= eps
        g = (m.energy(Xp) - m.energy(Xm)) / (2 * eps)
        assert -g == pytest.approx(F[k, 1], rel=1e-5, abs=1e-7 * np.max(np.abs(F)))
