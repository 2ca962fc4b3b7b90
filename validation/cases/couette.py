"""Start-up of plane Couette flow (50 um channel, top wall at 5 mm/s, bottom wall at rest) inside
the transient (t = 0.1 W^2/nu): relative L2 velocity error against the analytic series at several
resolutions, and its observed order of convergence.

    ibframe validate couette --solver fftns --json results/c_fft.json
"""
from __future__ import annotations

from ..base import Case, Real, options
from ._common import (ChannelOptions, CaseResult, channel_convergence, check_channel,
                      convergence_figure, convergence_summary)


@options
class Options(ChannelOptions):
    time: Real(gt=0) = 0.1
    """End time in units of the diffusion time W^2/nu (dimensionless). Default 0.1 (inside the
    start-up transient)."""


def measure(options: Options) -> CaseResult:
    """The convergence study as a record (``run`` gives its dict)."""
    return channel_convergence("couette", options)


def run(options: Options) -> dict:
    return measure(options).to_dict()


def check(options: Options) -> None:
    """Refuse, before any work, options the solver cannot run (:func:`._common.check_channel`)."""
    check_channel("couette", options)


summary = convergence_summary
figure = convergence_figure

CASE = Case("couette", "start-up of plane Couette flow (top wall 5 mm/s) at t = 0.1 W^2/nu: "
            "error and observed order against h", Options, run, summary, figure, check)
