"""Plane Poiseuille flow from rest to steady state (50 um channel, wall shear rate 1100 1/s):
relative L2 velocity error against the analytic profile at several resolutions, and its observed
order of convergence.

    ibframe validate poiseuille --solver lbm --tau 4.03 --json results/p_bgk.json
"""
from __future__ import annotations

from ..base import Case, Choice, Integers, Real, SolverName, options
from ._common import CaseResult, channel_convergence, convergence_figure, convergence_summary


@options
class Options:
    solver: SolverName() = "lbm"
    """Fluid solver (a registered one: lbm, fftns). Default lbm."""
    resolutions: Integers(ge=4) = (16, 32, 64)
    """Rows across the channel, one run each, e.g. 16,32,64 (the default)."""
    tau: Real(gt=0.5) = 1.0
    """LBM relaxation time kept fixed under refinement; sets dt = (tau - 1/2) h^2 / (3 nu) for
    every solver (dimensionless, > 1/2). Default 1."""
    collision: Choice("bgk", "trt") = "bgk"
    """LBM collision operator: bgk or trt (magic 3/16). Default bgk."""
    time: Real(gt=0) = 3.0
    """End time in units of the diffusion time W^2/nu (dimensionless). Default 3 (a steady
    state)."""
    precision: Choice("float64", "float32") = "float64"
    """LBM storage precision: float64 or float32. Default float64."""


def measure(options: Options) -> CaseResult:
    """The convergence study as a record (``run`` gives its dict)."""
    return channel_convergence("poiseuille", options)


def run(options: Options) -> dict:
    return measure(options).to_dict()


summary = convergence_summary
figure = convergence_figure

CASE = Case("poiseuille", "plane Poiseuille flow (1100 1/s) to steady state: error and observed "
            "order against h", Options, run, summary, figure)
