"""Plane Poiseuille flow from rest to steady state (50 um channel, wall shear rate 1100 1/s):
relative L2 velocity error against the analytic profile at several resolutions, and its observed
order of convergence.

    ibframe validate poiseuille --solver lbm --tau 4.03 --json results/p_bgk.json
"""
from __future__ import annotations

from ..base import Case, Real, options
from ._common import (ChannelOptions, CaseResult, channel_convergence, check_channel,
                      convergence_figure, convergence_summary)


@options
class Options(ChannelOptions):
    time: Real(gt=0) = 3.0
    """End time in units of the diffusion time W^2/nu (dimensionless). Default 3 (a steady
    state)."""


def measure(options: Options) -> CaseResult:
    """The convergence study as a record (``run`` gives its dict)."""
    return channel_convergence("poiseuille", options)


def run(options: Options) -> dict:
    return measure(options).to_dict()


def check(options: Options) -> None:
    """Refuse, before any work, options the solver cannot run (:func:`._common.check_channel`)."""
    check_channel("poiseuille", options)


summary = convergence_summary
figure = convergence_figure

CASE = Case("poiseuille", "plane Poiseuille flow (1100 1/s) to steady state: error and observed "
            "order against h", Options, run, summary, figure, check)
