"""IB time schemes, written once over the FluidSolver / IBCoupling / StructureSet interfaces.

A scheme is a class with ``step(solver, coupling, structures)`` advancing one ``solver.dt``,
registered by name with :func:`register_scheme`; a scene picks it with ``ib.scheme``.
"""
from __future__ import annotations


_SCHEMES: dict[str, type] = {}


def register_scheme(name):
    def deco(cls):
        cls.name = name
        _SCHEMES[name] = cls
        return cls
    return deco


def get_scheme(name: str):
    return _SCHEMES[name]()


def available_schemes() -> list[str]:
    """Names of the registered IB time schemes, in registration order."""
    return list(_SCHEMES)


def _own(X):
    """X itself when the markers can be moved in place (X^n is not needed after the move), else
    None (a new array)."""
    ok = X.flags.c_contiguous and X.flags.writeable and X.dtype.char == "d"
    return X if ok else None


@register_scheme("explicit")
class ExplicitScheme:
    """The explicit (forward Euler) IB step of Crowl & Fogelson 2010, section 2.3 (eq. 8, 11, 9):

    1. marker forces F^n = F(X^n)          (structure laws)
    2. f^n = spread(F^n, X^n)              (eq. 8)
    3. one fluid step under f^n            (eq. 11 for the LBM)
    4. U = interpolate(v, X^n)             (eq. 9; v the solver's physical velocity, for the
                                            LBM the Guo-corrected v = u + F dt / (2 rho))
    5. X^{n+1} = X^n + dt U                (x wrapped into the periodic box)

    Steps 2 and 4 act at the same positions, so the delta stencils are computed once.

    Without structures it is just the fluid step.
    """
    description = ("forward Euler IB step of Crowl & Fogelson 2010, section 2.3 (forces at X^n, "
                   "spread, fluid step, interpolate, move)")

    #: optional callable(phase) called at the end of each phase ("stencil", "forces", "spread",
    #: "fluid", "interpolate", "advance"): ``ibframe bench coupled`` times the phases with it
    timer = None

    def step(self, solver, coupling, structures) -> None:
        if structures is None or structures.n_markers == 0:
            solver.step(None, want_velocity=False)
            return
        tick = self.timer or _no_tick
        X = structures.X
        st = coupling.stencil(X)          # checked: names a marker that left the channel
        tick("stencil")
        F = structures.forces(X, solver.t)
        tick("forces")
        f = coupling.spread(X, F, stencil=st)
        tick("spread")
        solver.step(f, want_velocity=True)
        tick("fluid")
        U = coupling.interpolate(solver.velocity(), X, stencil=st)
        tick("interpolate")
        structures.U = U
        structures.X = coupling.advance(X, U, solver.dt, out=_own(X))
        tick("advance")


def _no_tick(phase) -> None:
    pass


@register_scheme("midpoint")
class MidpointScheme:
    """A second-order IB step (the midpoint rule of Peskin 2002, section 6, written over the
    fluid-solver contract so that it runs on any solver, including the LBM whose step cannot be
    split in halves):

    1. u^n = the solver's velocity at t^n;  X* = X^n + dt/2 interp(u^n, X^n)
    2. F* = F(X*, t^n + dt/2);  f* = spread(F*, X*)
    3. one fluid step under f*  (the force is held over the step: midpoint in time)
    4. X^{n+1} = X^n + dt interp((u^n + u^{n+1}) / 2, X*)

    Costs one extra interpolation and stencil and, for the LBM, a moments pass per step (the
    velocity at the end of a step is the one the next step starts from: the LBM keeps it).
    """
    description = ("second-order midpoint IB step (Peskin 2002, section 6): forces at the "
                   "half-step position, midpoint velocity")

    def step(self, solver, coupling, structures) -> None:
        if structures is None or structures.n_markers == 0:
            solver.step(None, want_velocity=False)
            return
        dt = solver.dt
        X = structures.X
        un = solver.current_velocity().copy()
        Xh = coupling.advance(X, coupling.interpolate(un, X, stencil=coupling.stencil(X, slot=0)),
                              0.5 * dt)
        st = coupling.stencil(Xh, slot=1)
        F = structures.forces(Xh, solver.t + 0.5 * dt)
        f = coupling.spread(Xh, F, stencil=st)
        solver.step(f, want_velocity=False)
        un += solver.current_velocity()
        un *= 0.5
        U = coupling.interpolate(un, Xh, stencil=st)
        structures.U = U
        structures.X = coupling.advance(X, U, dt, out=_own(X))
