"""The FFT solver's scene options: the ``[fftns]`` table and its ``[machine]`` keys (registered as
``FFTNSSolver.options`` and ``FFTNSSolver.machine_options``)."""
from __future__ import annotations

from typing import ClassVar, Literal, Optional

from ibframe.scene import Number, Quantity, scene_dataclass


@scene_dataclass
class FFTNSOptions:
    """FFT Navier-Stokes solver options (the ``[fftns]`` table; used when solver = 'fftns')."""

    #: keys that only mean something with another setting (giving them otherwise is an error)
    USED_ONLY_WITH: ClassVar[dict] = {k: ("domain.y_boundary", "walls")
                                      for k in ("tether_stiffness", "wall_gap", "marker_spacing")}

    advection: bool = True
    """Keep the advection term (Navier-Stokes); false drops it (Stokes flow, for Re << 1)."""
    grid: Literal["collocated", "mac"] = "mac"
    """Where the velocity lives: 'mac' (the default: staggered, u_x on the x-faces, u_y on the
    y-faces, compact differences, each component spread and interpolated on its own faces; no
    pressure-free checkerboard modes; membranes leak 10-90x less, ``ibframe validate fft-grid``)
    or 'collocated' (both components at the cell centres, centred differences: Peskin 2002's
    scheme, IB2d's; the default before 2026-12-24)."""
    tether_stiffness: Quantity("force_density", gt=0) = 1.0e10
    """Stiffness kappa of the springs tying wall markers to their targets, per unit wall length
    (traction per unit displacement), e.g. '1e10 N/m^3'; a marker's spring constant is kappa
    times the marker spacing, so the wall's slip does not change with the grid."""
    wall_gap: Optional[Quantity("length", gt=0)] = None
    """Fluid layer beyond each wall that closes the periodic box; must be >= half the delta
    support. Default: the full support (4 h for cosine4), or width/2 when the walls move relative
    to each other (so the fluid beyond them is not sheared at a rate ~ 1/h); then rounded up to
    an FFT-friendly box size."""
    marker_spacing: Number(gt=0, le=0.5) = 0.5
    """Wall marker spacing in units of h (<= 1/2: the no-leak spacing of Crowl & Fogelson 2010,
    section 2.2)."""


@scene_dataclass
class FFTNSMachine:
    """The FFT solver's keys of the ``[machine]`` table (machine settings, not physics)."""

    fft_backend: Literal["auto", "pyfftw", "numpy"] = "auto"
    """FFT library ('auto': pyFFTW when importable, else numpy.fft)."""
    fft_planning: Literal["estimate", "measure", "patient"] = "measure"
    """FFTW planning effort."""
