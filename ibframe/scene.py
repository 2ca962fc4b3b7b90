"""Scenes: a tree of frozen dataclasses, and the TOML loader that maps a file onto it.

A scene is Python data first; the TOML file is its serialisation. Every dimensional value is
written with its unit (``viscosity = "1.2 cP"``) and stored here as a float in SI units. pydantic
validates the tree (unknown keys, types, literals); the unit parsing and range checks are ours so
that each error is one line naming the key, the value and what is allowed.

Example
-------
>>> scene = load_scene("examples/poiseuille.toml")            # doctest: +SKIP
>>> scene.fluid.viscosity                                      # Pa s  # doctest: +SKIP
0.0012
"""
import contextlib
import contextvars
import dataclasses
import json
import math
import tomllib
import typing
from pathlib import Path
from typing import Annotated, Any, Literal, Optional

from pydantic import BeforeValidator, ConfigDict, ValidationError
from pydantic.dataclasses import dataclass as _pyd_dataclass
from pydantic_core import PydanticCustomError

from .errors import SceneError
from .units import DIMENSIONS, UnitError, parse_quantity

_CONFIG = ConfigDict(extra="forbid", use_attribute_docstrings=True, strict=False)

_SCHEME_ALIASES = {"seed": "explicit"}  # former scheme names still read from old scene files

#: True while the loader validates a scene read from a file or a dict: dimensional values must
#: carry their unit there (bare numbers are SI only for Python callers, see :func:`Quantity`)
_UNITS_REQUIRED = contextvars.ContextVar("ibframe_units_required", default=False)


def scene_dataclass(cls):
    """Decorator of a scene table: a frozen dataclass validated by pydantic (unknown keys
    rejected, a docstring under each field). Solvers declare their options with it."""
    return _pyd_dataclass(frozen=True, config=_CONFIG)(cls)



@dataclasses.dataclass(frozen=True)
class Dim:
    """Annotation marker: the physical dimension of a field (a key of ``units.DIMENSIONS``)."""

    dim: str


def _range_text(dim: str, gt, ge, lt, le) -> str:
    unit = DIMENSIONS[dim][0] if dim else ""
    parts = []
    if gt is not None:
        parts.append(f"> {gt:g} {unit}".strip())
    if ge is not None:
        parts.append(f">= {ge:g} {unit}".strip())
    if lt is not None:
        parts.append(f"< {lt:g} {unit}".strip())
    if le is not None:
        parts.append(f"<= {le:g} {unit}".strip())
    return " and ".join(parts)


def _check_range(x: float, dim: str, gt, ge, lt, le) -> None:
    bad = ((gt is not None and not x > gt) or (ge is not None and not x >= ge)
           or (lt is not None and not x < lt) or (le is not None and not x <= le))
    if bad:
        raise PydanticCustomError("scene_range", "must be {allowed}",
                                  {"allowed": _range_text(dim, gt, ge, lt, le)})


def Quantity(dim: str, *, gt=None, ge=None, lt=None, le=None):
    """Type of a scene field holding a physical quantity, stored as an SI float.

    In a scene file (and a dict given to :func:`load_scene`) the value must be a string with a
    unit of dimension ``dim``, so that a number typed from a paper cannot be misread. Python
    callers may also pass a pint quantity, and, when they build the dataclasses themselves
    (``Domain(length=100e-6, ...)``) or call ``load_scene(d, numbers_in_si=True)``, a plain
    number taken in SI units. Bounds are in SI units.
    """

    def _validate(v):
        try:
            x = parse_quantity(v, dim, bare_si=not _UNITS_REQUIRED.get())
        except UnitError as exc:
            raise PydanticCustomError("scene_unit", str(exc)) from None
        _check_range(x, dim, gt, ge, lt, le)
        return x

    return Annotated[float, BeforeValidator(_validate), Dim(dim)]


def Number(*, gt=None, ge=None, lt=None, le=None, integer=False):
    """Type of a dimensionless scene field (a plain TOML number), with bounds."""

    def _validate(v):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise PydanticCustomError("scene_type", "expected a plain number (no unit)")
        if integer and (not float(v).is_integer()):
            raise PydanticCustomError("scene_type", "expected a whole number")
        if not math.isfinite(float(v)):
            raise PydanticCustomError("scene_type", "expected a finite number")
        _check_range(float(v), "", gt, ge, lt, le)
        return int(v) if integer else float(v)

    return Annotated[int if integer else float, BeforeValidator(_validate)]


# ---------------------------------------------------------------------------------------------
# The scene tree
# ---------------------------------------------------------------------------------------------

#: the values of ``flow.drive``, one line each (``ibframe list``)
FLOW_DRIVES = {
    "none": "no drive: the fluid is left to itself (relaxation, decay)",
    "pressure": "a uniform pressure drop per length, flow.pressure_drop",
    "wall_shear_rate": "the pressure drop that gives plane Poiseuille flow this wall shear rate "
                       "(Crowl & Fogelson 2010, section 4.2)",
    "couette": "walls moving at flow.top_wall_velocity / bottom_wall_velocity (simple shear)",
    "body_force": "a uniform force density flow.body_force (also on a fully periodic box)",
}

#: the values of a cell's ``kind``, one line each (``ibframe list``)
CELL_KINDS = {
    "rbc": "red blood cell: biconcave rest shape (Crowl & Fogelson 2010, eq. 14-15), Skalak "
           "tension, Table I moduli",
    "platelet": "platelet: circular rest shape, 2 um, Hooke tension, Table II moduli",
    "ellipse": "an elliptical capsule with semi-axes cells.axes (Table II moduli by default)",
}

#: the named red-cell moduli a scene accepts (``cells[i].preset``, ``packing.preset``); their
#: values live in ``structures.membrane.RBC_PRESETS`` (a test keeps the two in step)
RBC_PRESET_NAMES = {
    "seed": "Table I of Crowl & Fogelson 2010 as written (G 6e-3, K 5e2 dyn/cm, E_B 2e-12 dyn cm)",
    "reduced": "Table I with K = 4 dyn/cm: an 11x larger explicit dt (README: 'How stiff is "
               "stiff enough')",
}


@scene_dataclass
class Domain:
    """The physical box: periodic in x; walls (or periodic) in y."""

    length: Quantity("length", gt=0)
    """Periodic extent in x (flow direction), e.g. '100 um'."""
    width: Quantity("length", gt=0)
    """Extent in y: the distance between the walls (channel width), e.g. '50 um'."""
    h: Quantity("length", gt=0)
    """Grid spacing; length and width must be whole multiples of it (to 1e-3 of a spacing)."""
    y_boundary: Literal["walls", "periodic"] = "walls"
    """'walls': no-slip walls at y = 0 and y = width; 'periodic': a fully periodic box."""


@scene_dataclass
class Fluid:
    """A Newtonian fluid (Crowl & Fogelson's plasma)."""

    viscosity: Quantity("dynamic_viscosity", gt=0)
    """Dynamic viscosity mu, e.g. '1.2 cP'."""
    density: Quantity("density", gt=0) = 1000.0
    """Mass density rho, e.g. '1 g/cm^3' (the default)."""


@scene_dataclass
class Flow:
    """How the flow is driven. Exactly the keys of the chosen ``drive`` may be given."""

    drive: Literal[tuple(FLOW_DRIVES)] = "none"
    """'pressure': uniform pressure drop; 'wall_shear_rate': the pressure drop that gives this
    wall shear rate in plane Poiseuille flow; 'couette': moving walls; 'body_force': a uniform
    force density (also on a fully periodic box); 'none': fluid left to itself."""
    pressure_drop: Optional[Quantity("pressure_gradient")] = None
    """-dp/dx, the pressure drop per unit length (positive drives flow in +x), e.g. '1e5 Pa/m'."""
    wall_shear_rate: Optional[Quantity("rate")] = None
    """Target wall shear rate of plane Poiseuille flow, e.g. '1100 1/s' (Crowl & Fogelson 2010, section 4.1)."""
    bottom_wall_velocity: Optional[Quantity("velocity")] = None
    """x-velocity of the wall at y = 0 (Couette), e.g. '0 m/s'."""
    top_wall_velocity: Optional[Quantity("velocity")] = None
    """x-velocity of the wall at y = width (Couette), e.g. '5 mm/s'."""
    body_force: Optional[tuple[Quantity("force_density"), Quantity("force_density")]] = None
    """Uniform force density (fx, fy), e.g. ['1e3 N/m^3', '0 N/m^3']."""
    initial: Literal["rest", "developed"] = "rest"
    """The flow at t = 0: 'rest' (the default) or 'developed', the drive's steady channel
    profile (plane Poiseuille and/or Couette; walled channels only), as Crowl & Fogelson 2010
    start their whole-blood runs (section 4.2), so no simulated time goes to the spin-up."""


@scene_dataclass
class Time:
    """Time stepping."""

    dt: Quantity("time", gt=0)
    """Time step, e.g. '2e-8 s'."""
    duration: Quantity("time", gt=0)
    """Simulated time of a run, e.g. '5 ms'."""


#: keys of the [ib] table that only stop a run (the blow-up guards and how often they look): a
#: restart may change them (:func:`ibframe.simulation._scene_core`)
IB_GUARD_KEYS = ("max_stretch", "max_area_change", "guard_interval")

#: the ``[ib]`` keys used only by ib.scheme = 'implicit' (refused with another scheme)
IMPLICIT_ONLY_KEYS = ("krylov_tolerance", "krylov_max_iterations", "preconditioner",
                      "preconditioner_refresh")


@scene_dataclass
class IBOptions:
    """Immersed-boundary coupling options."""

    delta: str = "peskin4"
    """Regularised delta kernel: 'peskin4' (the default: Peskin 2002's 4-point kernel, which
    interpolates linear fields exactly), 'cosine4' (Crowl & Fogelson 2010, eq. 10: it holds
    stiff bodies back, ``ibframe validate kernel-mobility``), 'roma3' (3-point: its explicit-IB
    limit with stiff membranes is 0.3x the others')."""
    scheme: Annotated[str, BeforeValidator(lambda v: _SCHEME_ALIASES.get(v, v))] = "explicit"
    """IB time scheme, by registry name: 'explicit' (Crowl & Fogelson 2010, section 2.3: forces
    at X^n, spread, fluid step, interpolate, move), 'midpoint' (second order: forces at the
    half-step position, midpoint velocity) or 'implicit' (backward Euler markers with the forces
    linearised, solved by GMRES on the fluid's linear response: stiff membranes at large dt; the
    FFT solver in Stokes mode). 'seed', its former name, is read as 'explicit'."""
    krylov_tolerance: Number(gt=0, lt=1) = 1e-8
    """ib.scheme = 'implicit': relative residual at which GMRES stops."""
    krylov_max_iterations: Number(ge=1, integer=True) = 100
    """ib.scheme = 'implicit': most GMRES iterations per step (a step that needs more stops the
    run with an error)."""
    preconditioner: Literal["mobility", "none"] = "mobility"
    """ib.scheme = 'implicit': GMRES preconditioner, 'mobility' (each body's exact block
    I - dt M_b J_b, M_b from the fluid's grid Green's function: ``ibframe.preconditioner``) or
    'none'."""
    preconditioner_refresh: Number(ge=1, integer=True) = 50
    """ib.scheme = 'implicit', ib.preconditioner = 'mobility': steps between re-assemblies of
    the preconditioner at the current markers (it lags in between; GMRES still solves the exact
    system)."""
    max_stretch: Number(gt=1) = 3.0
    """Blow-up guard: stop when a membrane edge is stretched past this ratio."""
    guard_interval: Number(ge=1, integer=True) = 50
    """Steps between the blow-up checks (non-finite values, stretch, area, density, Mach)."""
    max_area_change: Number(gt=0) = 0.2
    """Blow-up guard: stop when a cell's enclosed area changes by more than this fraction."""
    wall_repulsion_range: Quantity("length", ge=0) = 0.0
    """Channel walls only: membrane markers closer to a wall than this are pushed back with
    the traction wall_repulsion_stiffness x (range - distance), e.g. '0.5 um' (about h); 0, the
    default, is off, as in Crowl & Fogelson 2010, whose halfway bounce-back walls reach no marker
    before it is on them. It stands for the lubrication film a grid of spacing h cannot resolve;
    README "A wall that pushes back" measures what it changes."""
    wall_repulsion_stiffness: Quantity("force_density", gt=0) = 2.0e9
    """Stiffness of the wall repulsion, traction per unit overlap, e.g. '2e9 N/m^3' (the
    default: 1000 Pa at 0.5 um of overlap, 760 times the wall's viscous stress at 1100 1/s in
    1.2 cP; a marker's spring is this times its rest spacing, so refining the markers changes
    nothing)."""


@scene_dataclass
class Output:
    """What a run writes."""

    directory: str = "results"
    """Folder for the outputs (created if missing); relative to the working directory."""
    name: Optional[str] = None
    """File stem of the outputs (a plain file name: it cannot leave ``directory``); default: the
    scene's name."""
    interval: Optional[Quantity("time", gt=0)] = None
    """Simulated time between saved frames; default: duration / 10."""
    fields: tuple[Literal["velocity", "density"], ...] = ("velocity", "density")
    """Eulerian fields saved in each frame."""
    profile_plot: bool = True
    """Write a PNG of the x-averaged velocity profile (against the analytic one if known)."""


@scene_dataclass
class Checkpoint:
    """Checkpoints of a run (for ``ibframe run SCENE --restart FILE``)."""

    interval: Optional[Quantity("time", gt=0)] = None
    """Simulated time between checkpoints (default: none on a schedule, only on Ctrl-C/SIGTERM)."""
    wall_interval: Optional[Quantity("time", gt=0)] = None
    """Wall-clock time between checkpoints, e.g. '30 min'."""
    keep: Number(ge=1, integer=True) = 3
    """How many of the newest checkpoints to keep."""


@scene_dataclass
class Cell:
    """One immersed cell (an array of tables ``[[cells]]`` in the scene file).

    Moduli left out take the values of Crowl & Fogelson 2010: Table I for 'rbc' (Skalak G = 6e-3 dyn/cm,
    K = 5e2 dyn/cm, EB = 2e-12 dyn cm), Table II for 'platelet' and 'ellipse' (Hooke
    S = 1e-1 dyn/cm, EB = 2e-11 dyn cm).
    """

    kind: Literal[tuple(CELL_KINDS)]
    """'rbc' (biconcave rest shape, Crowl & Fogelson 2010, eq. 14-15), 'platelet' (circle), 'ellipse'."""
    center: tuple[Quantity("length"), Quantity("length")]
    """Centre (x, y), e.g. ['20 um', '25 um']."""
    angle_deg: Number() = 0.0
    """Orientation of the rest shape, degrees counter-clockwise from +x."""
    diameter: Optional[Quantity("length", gt=0)] = None
    """Diameter (rbc: 8 um, platelet: 2 um by default)."""
    axes: Optional[tuple[Quantity("length", gt=0), Quantity("length", gt=0)]] = None
    """Semi-axes (a, b) of an 'ellipse' rest shape."""
    initial_axes: Optional[tuple[Quantity("length", gt=0), Quantity("length", gt=0)]] = None
    """Start as an ellipse with these semi-axes instead of the rest shape (relaxation tests)."""
    preset: Optional[Literal[tuple(RBC_PRESET_NAMES)]] = None
    """Red-cell moduli by name (rbc only; default 'seed'): 'seed' is Table I of Crowl & Fogelson
    2010 as written, 'reduced' the same with a smaller area modulus K that changes the single
    cell's motion by less than 2 % and allows a larger explicit dt
    (``structures.membrane.RBC_PRESETS``; README: "Membrane presets"). Moduli given beside it
    win."""
    tension_law: Optional[Literal["skalak", "hookean"]] = None
    """Tension law (default: skalak for rbc, hookean otherwise)."""
    shear_modulus: Optional[Quantity("tension", ge=0)] = None
    """Skalak G, e.g. '6e-3 dyn/cm'."""
    area_modulus: Optional[Quantity("tension", ge=0)] = None
    """Skalak K, e.g. '5e2 dyn/cm'."""
    stiffness: Optional[Quantity("tension", ge=0)] = None
    """Hooke S, e.g. '1e-1 dyn/cm'."""
    bending_modulus: Optional[Quantity("bending_modulus", ge=0)] = None
    """EB, e.g. '2e-12 dyn*cm'."""
    marker_spacing: Number(gt=0) = 0.5
    """Marker spacing in units of h; above 0.5 cells may leak (Crowl & Fogelson 2010), and a warning says so."""


@scene_dataclass
class Packing:
    """Cells placed at random (``[packing]``), added to the ``[[cells]]`` listed by hand.

    Random sequential addition: each new cell gets a uniform random centre and orientation and is
    kept when it stays ``gap`` away from the walls and from every cell placed before; the draws
    come from the run's generator (``Scene.seed``), so a scene and a seed give one packing. Red
    cells take Crowl & Fogelson's Table I moduli and 8 um outline, platelets Table II and a circle.
    """

    hematocrit: Number(ge=0, lt=0.6) = 0.0
    """Red-cell area fraction of the domain (2D hematocrit), e.g. 0.4; the count is rounded."""
    platelets: Number(ge=0, integer=True) = 0
    """How many platelets to add."""
    platelet_diameter: Quantity("length", gt=0) = 2e-6
    """Platelet diameter (default 2 um)."""
    preset: Literal[tuple(RBC_PRESET_NAMES)] = "seed"
    """Moduli of the red cells placed (``cells[i].preset``): 'seed' (Table I) or 'reduced'."""
    gap: Optional[Quantity("length", ge=0)] = None
    """Smallest distance between two cells' markers (at least the largest marker spacing, so that
    outlines cannot cross unseen) and from a cell to a wall (at least h/2); default h."""
    max_attempts: Number(ge=1, integer=True) = 20000
    """Tries per cell before the packing gives up with an error naming the cell."""
    arrangement: Literal["random", "structured"] = "random"
    """'random': random sequential addition (jams near 37 % hematocrit at coarse grids, where the
    gap is large against the cell); 'structured': the seed's start (Crowl & Fogelson 2010,
    section 4.2: "placed in a structured way with some amount of randomness in both position
    and rotation"), a staggered lattice of slots, each cell jittered inside its own slot and the
    platelets spread evenly across the channel."""
    angle_jitter_deg: Number(ge=0, le=90) = 30.0
    """Largest rotation [degrees] of a cell from the flow direction in the 'structured'
    arrangement (smaller where a slot is too tight for it)."""
    marker_spacing: Number(gt=0) = 0.5
    """Marker spacing of the cells placed (``cells[i].marker_spacing``), in units of h; the
    seed's h/2 by default. Above 0.5 cells may leak, and a warning says so; the count of red
    cells for the hematocrit is that of the h/2 outline whatever the spacing."""


@scene_dataclass
class Machine:
    """Machine settings, kept apart from the physics. A solver may add keys of its own to this
    table (its ``machine_options`` dataclass, e.g. the FFT solver's ``fft_backend``)."""

    threads: Number(ge=0, integer=True) = 0
    """Threads of the compiled kernels and of the solvers' own libraries. 0 (the default):
    automatic, as many as the cores other processes leave free, measured at the start and every
    second of a run (:mod:`ibframe.threads`); N: exactly N (at most the machine's cores)."""


@scene_dataclass
class Scene:
    """A complete scene. ``solver`` picks the fluid solver by its registry name."""

    domain: Domain
    fluid: Fluid
    time: Time
    name: str = "scene"
    """A short name; the default file stem of the outputs."""
    solver: str = "lbm"
    """Fluid solver, by registry name ('lbm', 'fftns', or any registered solver); the default is
    the method of Crowl & Fogelson 2010."""
    flow: Flow = dataclasses.field(default_factory=Flow)
    ib: IBOptions = dataclasses.field(default_factory=IBOptions)
    output: Output = dataclasses.field(default_factory=Output)
    machine: Machine = dataclasses.field(default_factory=Machine)
    cells: tuple[Cell, ...] = ()
    """Immersed cells, ``[[cells]]`` tables."""
    packing: Packing = dataclasses.field(default_factory=Packing)
    seed: Number(ge=0, integer=True) = 0
    """Seed of the run's random-number generator (numpy PCG64): the cell packing and any
    stochastic model draw from it; its state is saved in checkpoints."""
    checkpoint: Checkpoint = dataclasses.field(default_factory=Checkpoint)
    solver_sections: tuple[tuple[str, Any], ...] = ()
    """Options of the fluid solvers, ``(solver name, options)`` pairs: the table named after a
    solver (``[lbm]``, ``[fftns]``), validated by the dataclass that solver registers as its
    ``options``. Filled by the loader (the chosen solver's always, others' when given)."""
    machine_sections: tuple[tuple[str, Any], ...] = ()
    """Solver-specific ``[machine]`` keys, ``(solver name, machine options)`` pairs (the
    dataclass a solver registers as its ``machine_options``). Filled by the loader."""

    def __post_init__(self):
        # one normal form (sorted by solver, the chosen solver's tables always present, each of
        # its solver's class), however the scene was made: equal scenes compare equal
        for field, which in (("solver_sections", "options"),
                             ("machine_sections", "machine_options")):
            given = dict(getattr(self, field))
            for name, opts in given.items():
                cls = _section_class(name, which)
                if cls is None or not isinstance(opts, cls):
                    raise SceneError(f"{name}: {field} holds a {type(opts).__name__}; the solver "
                                     f"'{name}' takes {getattr(cls, '__name__', 'none')}")
            if self.solver not in given:
                default = _default_section(self.solver, which)
                if default is not None:
                    given[self.solver] = default
            object.__setattr__(self, field, tuple(sorted(given.items())))

    def options_for(self, solver: str):
        """The options of ``solver`` (its ``[name]`` table; defaults when not given), or None
        for a solver that declares none."""
        return self._section(self.solver_sections, solver, "options")

    @property
    def solver_options(self):
        """The options of the chosen solver (``scene.options_for(scene.solver)``)."""
        return self.options_for(self.solver)

    def machine_options_for(self, solver: str):
        """The ``[machine]`` keys of ``solver`` (defaults when not given), or None."""
        return self._section(self.machine_sections, solver, "machine_options")

    @property
    def machine_options(self):
        """The chosen solver's ``[machine]`` keys."""
        return self.machine_options_for(self.solver)

    @staticmethod
    def _section(sections, solver: str, which: str):
        return dict(sections).get(solver) or _default_section(solver, which)


def _section_class(solver: str, which: str):
    """The options (``which = 'options'``) or machine-options class the solver registers."""
    from .registry import get_solver
    cls = get_solver(solver)
    return cls.options if which == "options" else cls.machine_options


def _default_section(solver: str, which: str):
    cls = _section_class(solver, which)
    return None if cls is None else cls()


_FLOW_KEYS = {
    "none": set(),
    "pressure": {"pressure_drop"},
    "wall_shear_rate": {"wall_shear_rate"},
    "couette": {"bottom_wall_velocity", "top_wall_velocity"},
    "body_force": {"body_force"},
}


def _check_flow(scene: "Scene") -> None:
    flow = scene.flow
    given = {k for k in ("pressure_drop", "wall_shear_rate", "bottom_wall_velocity",
                         "top_wall_velocity", "body_force") if getattr(flow, k) is not None}
    allowed = _FLOW_KEYS[flow.drive]
    for k in sorted(given - allowed):
        raise SceneError(f"flow.{k}: not used with flow.drive = '{flow.drive}' "
                         f"(that drive takes: {', '.join(sorted(allowed)) or 'no keys'})")
    if flow.drive == "pressure" and "pressure_drop" not in given:
        raise SceneError("flow.pressure_drop: required with flow.drive = 'pressure' (e.g. '1e5 Pa/m')")
    if flow.drive == "wall_shear_rate" and "wall_shear_rate" not in given:
        raise SceneError("flow.wall_shear_rate: required with flow.drive = 'wall_shear_rate' "
                         "(e.g. '1100 1/s')")
    if flow.drive == "couette" and not given & allowed:
        raise SceneError("flow.top_wall_velocity: flow.drive = 'couette' needs "
                         "top_wall_velocity and/or bottom_wall_velocity (e.g. '5 mm/s')")
    if flow.drive == "body_force" and "body_force" not in given:
        raise SceneError("flow.body_force: required with flow.drive = 'body_force'")
    if flow.initial == "developed" and (scene.domain.y_boundary != "walls"
                                        or flow.drive in ("none", "body_force")):
        raise SceneError(f"flow.initial = 'developed': needs a walled channel driven by "
                         f"'pressure', 'wall_shear_rate' or 'couette' (here: drive = "
                         f"'{flow.drive}', y_boundary = '{scene.domain.y_boundary}'); use "
                         "'rest'")
    if scene.domain.y_boundary == "periodic" and flow.drive in ("wall_shear_rate", "couette"):
        raise SceneError(f"flow.drive = '{flow.drive}': needs walls, but domain.y_boundary = "
                         "'periodic' (use 'pressure', 'body_force' or 'none')")


def _grid_counts(domain: Domain) -> tuple[int, int]:
    counts = []
    for key in ("length", "width"):
        n = getattr(domain, key) / domain.h
        if abs(n - round(n)) > 1e-3 or round(n) < 1:
            raise SceneError(f"domain.{key} = {getattr(domain, key):.6g} m is {n:.6g} grid "
                             f"spacings of domain.h = {domain.h:.6g} m: must be a whole number")
        counts.append(int(round(n)))
    return counts[0], counts[1]


def grid_shape(domain: Domain) -> tuple[int, int]:
    """(nx, ny): the number of grid cells along x (length) and y (width)."""
    return _grid_counts(domain)


# ---------------------------------------------------------------------------------------------
# Loading, overriding, serialising
# ---------------------------------------------------------------------------------------------

def _format_validation_error(exc: ValidationError, prefix: tuple = ()) -> str:
    errs = exc.errors(include_url=False)
    # an unknown key explains a missing one (a misspelling): report it first
    errs.sort(key=lambda e: e["type"] != "unexpected_keyword_argument")
    err = errs[0]
    parts = tuple(prefix) + tuple(err["loc"])
    loc = "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in parts).lstrip(".")
    loc = loc or "scene"
    inp = err.get("input")
    typ = err["type"]
    if typ == "unexpected_keyword_argument":
        if len(parts) == 2:
            hint = _other_solver_hint(parts[0], parts[1])
            if hint:
                return f"{loc}: {hint}"
        return f"{loc}: unknown key (check the spelling; see the Scene dataclasses in ibframe.scene)"
    if typ == "missing_argument" or typ == "missing":
        return f"{loc}: required key is missing"
    shown = json.dumps(inp) if isinstance(inp, (str, int, float, bool)) else repr(inp)
    if isinstance(inp, dict):
        shown = "{...}"
    msg = err["msg"]
    if typ in ("tuple_type", "list_type"):
        msg = ("must be an array of tables: write each cell as its own [[cells]] table"
               if loc == "cells" else "must be a list, e.g. [\"a\", \"b\"] (a TOML array)")
    elif typ in ("too_long", "too_short"):
        n = (err.get("ctx") or {}).get("max_length" if typ == "too_long" else "min_length")
        msg = f"must have {n} items" + (", e.g. [\"10 um\", \"5 um\"] (x, y)"
                                         if parts[-1] in ("center", "axes", "initial_axes",
                                                          "body_force") else "")
    elif typ in ("dataclass_type", "model_type", "dict_type"):
        msg = f"must be a table of keys ([{loc}] in the scene file)"
    return f"{loc} = {shown}: {msg}"


def _other_solver_hint(section: str, key: str) -> "str | None":
    """'an FFT-solver option, not a key of [lbm] (...)' when ``key``, unknown in ``section`` (a
    solver's table), is an option of another registered solver."""
    from .registry import available_solvers, get_solver
    names = available_solvers()
    if section not in names:
        return None
    for other in names:
        if other == section:
            continue
        cls = get_solver(other)
        if cls.options is not None and key in {f.name for f in dataclasses.fields(cls.options)}:
            return (f"{cls.option_noun}, not a key of [{section}] (it belongs in [{other}] "
                    f"and is used only when solver = '{other}')")
    return None


def _set_override(raw: dict, assignment: str) -> None:
    if "=" not in assignment:
        raise SceneError(f"--set {assignment!r}: expected section.key=value")
    path, value = assignment.split("=", 1)
    keys = [k.strip() for k in path.strip().split(".")]
    if not all(keys):
        raise SceneError(f"--set {assignment!r}: expected section.key=value")
    try:
        parsed = tomllib.loads(f"v = {value}")["v"]
    except tomllib.TOMLDecodeError:
        parsed = value.strip()
    node = raw
    for k in keys[:-1]:
        nxt = node.setdefault(k, {})
        if not isinstance(nxt, dict):
            raise SceneError(f"--set {assignment!r}: '{k}' is not a section")
        node = nxt
    node[keys[-1]] = parsed


def read_scene_dict(path: "str | Path") -> dict:
    """Read a TOML scene file into a plain dict (no validation). Raises SceneError."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise SceneError(f"scene file {str(p)!r}: cannot be read ({exc.strerror})") from None
    if data[:8] == b"\x89HDF\r\n\x1a\n":
        raise SceneError(f"scene file {str(p)!r}: is an HDF5 file (a run's output or a "
                         "checkpoint), not a TOML scene; continue a run with --restart, draw it "
                         "with ibframe plot")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SceneError(f"scene file {str(p)!r}: not UTF-8 text (byte {exc.start})") from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"scene file {str(p)!r}: TOML syntax error: {exc}") from None
    raw.setdefault("name", p.stem)
    return raw


#: overrides every scene loaded in this context gets after its own (``ibframe validate CASE --set
#: ...``: the case builds its scenes, the user's settings apply to each): see
#: :func:`scene_overrides`
_CONTEXT_OVERRIDES: "contextvars.ContextVar[tuple[str, ...]]" = contextvars.ContextVar(
    "ibframe_scene_overrides", default=())


@contextlib.contextmanager
def scene_overrides(overrides):
    """Within the block, every :func:`load_scene` applies ``overrides`` ("section.key=value"
    strings, as ``--set``) after the scene's own values and its call's overrides -- except an
    override of another solver's table (``fftns.*`` on an LBM scene), which that scene skips.
    Used by ``ibframe validate / compare / bench --set`` so that a setting reaches every scene
    a case builds (e.g. ``--set fftns.grid=mac``)."""
    items = tuple(overrides)
    for o in items:
        if not isinstance(o, str) or "=" not in o or "." not in o.partition("=")[0]:
            raise SceneError(f"--set {o!r}: must be SECTION.KEY=VALUE")
    token = _CONTEXT_OVERRIDES.set(_CONTEXT_OVERRIDES.get() + items)
    try:
        yield
    finally:
        _CONTEXT_OVERRIDES.reset(token)


def load_scene(source: "str | Path | dict", overrides: "list[str] | tuple[str, ...]" = (),
               solver: "str | None" = None, numbers_in_si: bool = False) -> Scene:
    """Load and validate a scene.

    Parameters
    ----------
    source : path to a TOML file, a dict with the same structure, or a Scene (returned as it
        is, or re-validated with the overrides and solver).
    overrides : ``"section.key=value"`` strings applied after reading (the CLI's ``--set``);
        the value is read as TOML when it parses (``2``, ``"1 um"``, ``true``), else as a string.
    solver : if given, replaces the scene's ``solver`` (the CLI's ``--solver``).
    numbers_in_si : with a dict source, accept bare numbers for dimensional values as SI
        (pint quantities are always accepted from Python; a file must write every unit).

    Raises
    ------
    SceneError
        One line naming the key, the value and what is allowed.
    """
    if isinstance(overrides, str) or not all(isinstance(o, str) for o in overrides):
        raise SceneError(f"overrides: must be a list of 'section.key=value' strings, got "
                         f"{overrides!r}")
    context = _CONTEXT_OVERRIDES.get()
    if isinstance(source, Scene):
        if not overrides and solver is None and not context:
            return source
        source = scene_to_dict(source)
    if isinstance(source, dict):
        raw = _deep_copy(source)
    elif isinstance(source, (str, Path)):
        raw = read_scene_dict(source)
    else:
        raise SceneError(f"load_scene: source must be a path to a TOML file, a dict or a "
                         f"Scene, got {type(source).__name__}")
    for assignment in overrides:
        _set_override(raw, assignment)
    if solver is not None:
        raw["solver"] = solver
    if context:
        from .registry import available_solvers
        own = raw.get("solver", Scene.__dataclass_fields__["solver"].default)
        others = set(available_solvers()) - {own}
        for assignment in context:
            if assignment.partition(".")[0].strip() not in others:
                _set_override(raw, assignment)
    return scene_from_dict(raw, numbers_in_si=numbers_in_si)


def _deep_copy(obj):
    """A copy of nested dicts and lists (pint quantities and other leaves are kept as they are)."""
    if isinstance(obj, dict):
        return {k: _deep_copy(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_deep_copy(v) for v in obj]
    return obj


def scene_from_dict(raw: dict, numbers_in_si: bool = False) -> Scene:
    """Validate a plain dict (as read from TOML) into a :class:`Scene`. Raises SceneError.

    The tables named after a registered solver (``[lbm]``, ``[fftns]``) are validated by that
    solver's ``options`` dataclass, and keys of ``[machine]`` beyond the core's by the solvers'
    ``machine_options``. ``numbers_in_si`` : accept bare numbers for dimensional values, in SI
    units (for Python callers; a scene file must write every unit).
    """
    if not isinstance(raw, dict):
        raise SceneError("scene: expected a table of sections")
    token = _UNITS_REQUIRED.set(not numbers_in_si)
    try:
        raw = dict(raw)
        for key in ("solver_sections", "machine_sections"):
            if key in raw:
                raise SceneError(f"{key}: unknown key (check the spelling; see the Scene "
                                 "dataclasses in ibframe.scene)")
        solver = raw.get("solver", Scene.__dataclass_fields__["solver"].default)
        _check_solver(solver)
        given = {name: set(t) for name, t in raw.items() if isinstance(t, dict)}
        raw["solver_sections"], raw["machine_sections"] = _solver_sections(raw, solver)
        try:
            scene = Scene(**raw)
        except ValidationError as exc:
            raise SceneError(_format_validation_error(exc)) from None
        except TypeError as exc:  # e.g. a section given as a plain value
            raise SceneError(f"scene: {exc}") from None
    finally:
        _UNITS_REQUIRED.reset(token)
    _check_flow(scene)
    _grid_counts(scene.domain)  # SceneError unless length and width are whole multiples of h
    _check_registries(scene)
    _check_grid_size(scene)
    _check_time(scene)
    _check_output_name(scene)
    _check_ignored_keys(scene, given)
    return scene


def _check_solver(solver) -> None:
    from .registry import available_solvers
    solvers = available_solvers()
    if not isinstance(solver, str) or solver not in solvers:
        raise SceneError(f"solver = {solver!r}: unknown solver (available: "
                         f"{', '.join(sorted(solvers))})")


def _validate_section(cls, table, prefix: tuple):
    if not isinstance(table, dict):
        raise SceneError(f"{'.'.join(prefix)}: expected a table of keys, got {table!r}")
    try:
        return cls(**table)
    except ValidationError as exc:
        raise SceneError(_format_validation_error(exc, prefix)) from None


def _solver_sections(raw: dict, solver: str):
    """Pop the solvers' tables (and their keys of [machine]) from ``raw`` and validate them:
    ((name, options), ...), ((name, machine options), ...); the chosen solver's always."""
    from .registry import available_solvers, get_solver
    names = available_solvers()
    sections = {}
    for name in names:
        if name in raw:
            cls = get_solver(name).options
            if cls is None:
                raise SceneError(f"{name}: the solver '{name}' takes no options table")
            sections[name] = _validate_section(cls, raw.pop(name), (name,))
    if solver not in sections and get_solver(solver).options is not None:
        sections[solver] = get_solver(solver).options()
    machine = {}
    table = raw.get("machine")
    if isinstance(table, dict):
        core = {f.name for f in dataclasses.fields(Machine)}
        extra = {k: v for k, v in table.items() if k not in core}
        raw["machine"] = {k: v for k, v in table.items() if k in core}
        owners = {}
        for name in names if extra else ():
            cls = get_solver(name).machine_options
            for f in dataclasses.fields(cls) if cls is not None else ():
                owners.setdefault(f.name, name)
        per = {}
        for k, v in extra.items():
            if k not in owners:
                raise SceneError(f"machine.{k}: unknown key (check the spelling; see the Scene "
                                 "dataclasses in ibframe.scene and the solvers' machine_options)")
            per.setdefault(owners[k], {})[k] = v
        for name, t in per.items():
            machine[name] = _validate_section(get_solver(name).machine_options, t, ("machine",))
    if solver not in machine and get_solver(solver).machine_options is not None:
        machine[solver] = get_solver(solver).machine_options()
    return tuple(sections.items()), tuple(machine.items())


def _check_grid_size(scene: Scene) -> None:
    """At least the delta kernel's support of grid cells across each direction: a narrower
    grid cannot hold one marker's stencil without it overlapping its own periodic image."""
    from .delta import get_delta
    support = get_delta(scene.ib.delta).support
    nx, ny = _grid_counts(scene.domain)
    for key, n in (("length", nx), ("width", ny)):
        if n < support:
            raise SceneError(f"domain.{key} = {getattr(scene.domain, key):.6g} m is {n} grid "
                             f"spacing{'s' if n != 1 else ''} of domain.h: needs at least "
                             f"{support} (the support of ib.delta = '{scene.ib.delta}')")


#: the most time steps one run may take (1e12 steps is years of wall time)
MAX_STEPS = 10 ** 12


def _check_time(scene: Scene) -> None:
    t = scene.time
    if t.duration < t.dt * (1 - 1e-9):
        raise SceneError(f"time.duration = {t.duration:.6g} s: shorter than one time step "
                         f"(time.dt = {t.dt:.6g} s); it must be >= time.dt")
    fields = scene.output.fields
    for f in fields:
        if fields.count(f) > 1:
            raise SceneError(f"output.fields: {f!r} is listed {fields.count(f)} times; list "
                             "each field once")


def check_step_count(scene: Scene) -> None:
    """At most :data:`MAX_STEPS` steps in a run (checked when a model is built, after the
    solver's own checks of dt)."""
    t = scene.time
    if t.duration / t.dt > MAX_STEPS:
        raise SceneError(f"time.duration = {t.duration:.6g} s is {t.duration / t.dt:.3g} steps "
                         f"of time.dt = {t.dt:.6g} s: must be at most {MAX_STEPS:.0e} steps "
                         f"(time.duration <= {MAX_STEPS * t.dt:.3g} s)")


def steps_of(scene: Scene, duration: "float | None" = None) -> tuple[int, float, bool]:
    """(steps, end time [s], whether ``duration`` (default: time.duration) is a whole number of
    steps): a run advances a whole number of steps, rounding the duration up."""
    d = scene.time.duration if duration is None else duration
    n = max(1, int(math.ceil(d / scene.time.dt - 1e-9)))
    return n, n * scene.time.dt, abs(n * scene.time.dt - d) <= 1e-9 * d


#: what an output file stem may not be or contain (it must stay inside output.directory)
_BAD_STEM = "a plain file name inside output.directory (not empty, no '/' or '\\', not starting with '.')"


def _bad_stem(stem: str) -> bool:
    return (not stem or stem.strip() != stem or stem.startswith(".") or "/" in stem
            or "\\" in stem or "\0" in stem or stem in (".", ".."))


def _check_output_name(scene: Scene) -> None:
    if scene.output.name is not None:
        if _bad_stem(scene.output.name):
            raise SceneError(f"output.name = {scene.output.name!r}: must be {_BAD_STEM}")
    elif _bad_stem(scene.name):
        raise SceneError(f"name = {scene.name!r}: is the outputs' file stem (output.name is not "
                         f"set), so it must be {_BAD_STEM}; or set output.name")


def _resolve(scene: Scene, section, path: str):
    """The value at a dotted ``path`` of the scene ('domain.y_boundary'), or of ``section``
    for a bare field name."""
    if "." not in path:
        return getattr(section, path)
    obj = scene
    for part in path.split("."):
        obj = scene.options_for(part) if obj is scene and part in dict(scene.solver_sections) \
            else getattr(obj, part)
    return obj


def _check_ignored_keys(scene: Scene, given: dict) -> None:
    """A key given (with a value other than its default) in a table whose other settings make it
    unused is an error, as an unknown key is: a section class lists such keys in ``USED_ONLY_WITH`` (key -> (path, value)), e.g.
    the LBM's ``trt_magic`` -> ('collision', 'trt')."""
    for name, opts in scene.solver_sections:
        if name != scene.solver:
            continue                  # another solver's table is unused as a whole
        rules = getattr(type(opts), "USED_ONLY_WITH", {})
        defaults = {f.name: f.default for f in dataclasses.fields(opts)}
        for key in sorted(given.get(name, set()) & set(rules)):
            if getattr(opts, key) == defaults.get(key):
                continue              # the default written out (a saved scene lists them all)
            path, want = rules[key]
            have = _resolve(scene, opts, path)
            if have != want:
                where = path if "." in path else f"{name}.{path}"
                raise SceneError(f"{name}.{key}: used only with {where} = {want!r} (it is "
                                 f"{have!r}); remove the key or change {where}")


def _check_registries(scene: Scene) -> None:
    from .delta import DELTA_KERNELS
    from .stepping import available_schemes

    if scene.ib.delta not in DELTA_KERNELS:
        raise SceneError(f"ib.delta = {scene.ib.delta!r}: unknown delta kernel (available: "
                         f"{', '.join(sorted(DELTA_KERNELS))})")
    if scene.ib.scheme not in available_schemes():
        raise SceneError(f"ib.scheme = {scene.ib.scheme!r}: unknown IB time scheme (available: "
                         f"{', '.join(available_schemes())})")
    from .registry import get_solver
    from .stepping import needs_linear_fluid
    implicit = needs_linear_fluid(scene.ib.scheme)
    if implicit and not get_solver(scene.solver).linear_in_force(scene.solver_options):
        raise SceneError(f"ib.scheme = {scene.ib.scheme!r}: needs a fluid step that is linear in "
                         f"the force, which solver = {scene.solver!r} with these options does not "
                         "have; use solver = 'fftns' with fftns.advection = false (Stokes flow) "
                         "or solver = 'lbm' with lbm.precision = 'float64'")
    defaults = IBOptions()
    for key in IMPLICIT_ONLY_KEYS:
        if getattr(scene.ib, key) != getattr(defaults, key) and not implicit:
            raise SceneError(f"ib.{key}: used only with ib.scheme = 'implicit' (it is "
                             f"{scene.ib.scheme!r}); remove the key or change ib.scheme")


def _to_plain(obj, hint=None):
    """Dataclass tree -> TOML-ready dict with quantities written back as 'value unit' strings."""
    if dataclasses.is_dataclass(obj):
        hints = typing.get_type_hints(type(obj), include_extras=True)
        out = {}
        for f in dataclasses.fields(obj):
            v = getattr(obj, f.name)
            if v is None or f.name in ("solver_sections", "machine_sections"):
                continue
            out[f.name] = _to_plain(v, hints[f.name])
        if isinstance(obj, Scene):
            for name, opts in obj.solver_sections:
                out[name] = _to_plain(opts)
            for _, opts in obj.machine_sections:
                out.setdefault("machine", {}).update(_to_plain(opts))
        return out
    dim = _find_dim(hint)
    if isinstance(obj, tuple):
        args = typing.get_args(_strip_optional(hint))
        return [_to_plain(v, args[0] if args else None) for v in obj]
    if dim is not None and isinstance(obj, float):
        return f"{obj!r} {DIMENSIONS[dim][0]}"
    return obj


def _strip_optional(hint):
    if typing.get_origin(hint) is typing.Union:
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        return args[0] if args else hint
    return hint


def _find_dim(hint) -> "str | None":
    hint = _strip_optional(hint)
    if typing.get_origin(hint) is Annotated:
        for m in hint.__metadata__:
            if isinstance(m, Dim):
                return m.dim
    return None


def scene_to_dict(scene: Scene) -> dict:
    """A plain dict that :func:`scene_from_dict` maps back onto an equal scene (units as text)."""
    return _to_plain(scene)


def scene_to_json(scene: Scene) -> str:
    """The scene as JSON text (quantities as 'value SI-unit' strings), for output files."""
    return json.dumps(scene_to_dict(scene), indent=1, sort_keys=True)
