"""The LBM's scene options: the ``[lbm]`` table (registered as ``LBMSolver.options``)."""
from __future__ import annotations

from typing import ClassVar, Literal

from ibframe.scene import Number, scene_dataclass


@scene_dataclass
class LBMOptions:
    """Lattice Boltzmann solver options (the ``[lbm]`` table; used when solver = 'lbm')."""

    #: keys that only mean something with another setting (giving them otherwise is an error)
    USED_ONLY_WITH: ClassVar[dict] = {"trt_magic": ("collision", "trt")}
    #: one line per value of the choice fields, for ``ibframe list``
    CHOICES: ClassVar[dict] = {"collision": {
        "bgk": "single relaxation time (Crowl & Fogelson 2010, eq. 1); its halfway bounce-back "
               "wall sits at a tau-dependent distance",
        "trt": "two relaxation times (Ginzburg); with trt_magic = 3/16 halfway bounce-back is "
               "exact for Poiseuille flow at any tau"}}

    collision: Literal["bgk", "trt"] = "bgk"
    """'bgk' (Crowl & Fogelson 2010, eq. 1) or 'trt' (two relaxation times)."""
    trt_magic: Number(gt=0) = 3.0 / 16.0
    """TRT magic parameter Lambda = (tau+ - 1/2)(tau- - 1/2); 3/16 makes halfway bounce-back exact
    for Poiseuille flow."""
    precision: Literal["float64", "float32"] = "float64"
    """Storage precision of the populations."""
    max_mach: Number(gt=0, le=0.3) = 0.1
    """Largest lattice Mach number u_max / c_s accepted before a run (compressibility error grows
    as Ma^2); during a run, a Mach number above 2 x max_mach (or 0.5) stops it."""
    max_density_deviation: Number(gt=0) = 0.05
    """Blow-up guard: stop when max |rho - rho0| / rho0 exceeds this."""
