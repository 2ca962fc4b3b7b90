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


def needs_linear_fluid(name: str) -> bool:
    """Whether the scheme ``name`` needs a fluid step linear in the force (and so treats the
    structure forces implicitly): the ``implicit`` scheme."""
    return bool(getattr(_SCHEMES[name], "needs_linear_fluid", False))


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


@register_scheme("implicit")
class LinearlyImplicitScheme:
    """A linearly implicit IB step: backward Euler in the markers, the structure forces
    linearised about X^n, the spreading and interpolation operators lagged at X^n (the
    semi-implicit discretisations of Newren, Fogelson, Guy & Kirby 2007, J. Comput. Phys. 222,
    and 2008, CMAME 197; the lagged-operator, linearised-force form of Ceniceros, Fisher & Roma
    2009, J. Comput. Phys. 228)::

        X^{n+1} = X^n + dt S*(X^n) u^{n+1}
        u^{n+1} = u_0 + L S(X^n) [F^n + J (X^{n+1} - X^n)]

    with u_0 the step's velocity without IB force, L the linear response of one fluid step to a
    force density (:meth:`ibframe.fluid.FluidSolver.force_response`: for the FFT solver in Stokes
    mode dt A P / rho, one forward and one inverse FFT), S / S* spreading / interpolation
    (Crowl & Fogelson 2010, eq. 8 / 9), F^n = F(X^n, t^n) and J = dF/dX at X^n. The displacement
    d = X^{n+1} - X^n then solves

        (I - dt S* L S J) d = d_e,        d_e = dt S*(u_0 + L S F^n),

    where d_e is the explicit step's displacement (:meth:`FluidSolver.preview_velocity`). J v is
    a central difference of the forces, (F(X + e v) - F(X - e v)) / (2 e), the markers moved by
    at most ``JACOBIAN_STEP`` h. The system (2N unknowns) is solved matrix-free by GMRES
    (scipy.sparse.linalg.gmres, relative tolerance ``ib.krylov_tolerance``, at most
    ``ib.krylov_max_iterations`` inner iterations); each application costs two force
    evaluations, one spread, one fluid response and one interpolation.

    Preconditioner (``ib.preconditioner = "mobility"``, the default): right preconditioning by
    P = blockdiag_b (I - dt M_b J_b), each body's exact mobility and force Jacobian
    (:mod:`ibframe.preconditioner`), LU-factorised, started from d = P^{-1} d_e. It is
    re-assembled every ``ib.preconditioner_refresh`` steps, at the step after a solve that took
    more than ``REFRESH_GROWTH`` x the iterations of the first solve after the last assembly
    plus ``REFRESH_SLACK``, and once more within a step whose solve failed with an older one.
    Measured on the seed's red cell (K = 500 dyn/cm, h = 1/7 um, 557 markers with the walls):
    the system's condition number 1126 at dt = 1e-7 s falls to 1.26 preconditioned; GMRES
    needs 3.2 iterations a step at 1e-7 s (43.0 without), 10.5 at 5e-7 s (no convergence in
    100 without) and 11.1 at 1e-6 s (``validation/implicit_cost.py``, README "Stiff membranes
    at large dt"). ``"none"``: plain GMRES from d_e. The fluid step is then
    taken under S(X^n)[F^n + J d], so the markers, moved with the interpolated velocity, move by
    d (to the Krylov tolerance). For a force that is the gradient of an elastic energy the
    linearised backward Euler step damps every mode the explicit one amplifies: the stiff
    membrane's dt limit goes away (the accuracy in dt remains first order).

    The scheme needs a fluid step that is affine in the force, or linearised by its solver
    (:meth:`FluidSolver.linear_in_force`): the FFT solver with ``fftns.advection = false``
    (L exact), or the LBM in float64 (L by central differences of one step on a copy of the
    populations: two LBM steps per application; its response is local, so the preconditioner's
    table, taken in mid-channel, holds everywhere away from the walls).
    Per-step costs are kept: :attr:`last_iterations`, :attr:`applications` (all steps),
    :attr:`last_residual` (the true relative residual ||d_e - A d|| / ||d_e|| of the last
    step, one more application, checked against the tolerance).
    """
    description = ("linearly implicit IB step (backward Euler markers, forces linearised at X^n; "
                   "Newren et al. 2007, Ceniceros et al. 2009): GMRES on the fluid's linear "
                   "response, for stiff membranes at large dt (FFT solver in Stokes mode, or "
                   "the LBM in float64)")
    #: the Jacobian's finite-difference step: the largest marker displacement [units of h].
    #: Round-off in the differenced forces puts a floor under the reachable residual (measured,
    #: the seed's red cell, K = 500 dyn/cm, first step: 2.5e-10 at dt = 1e-7 s and 2.3e-9 at
    #: 1e-6 s with 1e-4 h; 2.5e-11 and 2.0e-10 with 1e-3 h; 1e-8 at 1e-6 s with 1e-2 h, where
    #: the truncation error takes over), so 1e-3 h
    JACOBIAN_STEP = 1e-3
    #: a solve that takes more than REFRESH_GROWTH x the iterations of the first solve after the
    #: preconditioner's last assembly, plus REFRESH_SLACK, re-assembles it at the next step
    #: (measured on the seed's red cell, K = 500 dyn/cm, dt = 1e-6 s, 200 steps: with a fixed
    #: refresh every 50 steps the iterations grew from 4 to 123 in 40 steps and the run failed;
    #: with (growth, slack) = (2, 4) 6.7 iterations per step and 36 ms per step, (3, 10) 11.1
    #: and 20 ms, (5, 30) 20.7 and 23 ms: an assembly costs about 400 applications)
    REFRESH_GROWTH, REFRESH_SLACK = 3, 10
    #: the scheme needs a fluid step affine in the force (checked when the scene is loaded)
    needs_linear_fluid = True

    def __init__(self):
        self.tolerance = 1e-8
        self.max_iterations = 100
        self.last_iterations = 0
        self.last_residual = 0.0
        self.applications = 0
        self.steps = 0
        self.preconditioner = "mobility"
        self.refresh = 50
        self._pc = None
        self._fresh = False        # the preconditioner was assembled for this step
        self._base_iterations = 0  # iterations of the first solve after the last assembly
        self._stale = False        # the last solve took too many: re-assemble at the next step
        self.setup_seconds = 0.0

    def configure(self, scene) -> None:
        """Take the Krylov and preconditioner settings from ``scene.ib``."""
        self.tolerance = float(scene.ib.krylov_tolerance)
        self.max_iterations = int(scene.ib.krylov_max_iterations)
        self.preconditioner = str(scene.ib.preconditioner)
        self.refresh = int(scene.ib.preconditioner_refresh)

    def _preconditioner(self, solver, coupling, structures, X, st, t, dt, h_step):
        """The block mobility preconditioner (:mod:`ibframe.preconditioner`), built on the first
        step (one tabulated fluid response) and re-assembled at X^n every ``refresh`` steps or
        when the last solve marked it stale (``REFRESH_GROWTH``, ``REFRESH_SLACK``); None when
        ``ib.preconditioner = "none"``."""
        if self.preconditioner == "none":
            return None
        import time

        from . import preconditioner as pcm
        t0 = time.perf_counter()
        if self._pc is None:
            mob = pcm.GridMobility(coupling, solver.force_response)
            self._pc = pcm.BlockMobilityPreconditioner(mob, pcm.body_ranges(structures))
        self._fresh = self.steps % self.refresh == 0 or not self._pc.factors or self._stale
        if self._fresh:
            self._pc.update(X, st, lambda Y: structures.forces(Y, t).copy(), dt, h_step)
            self._stale = False
        self.setup_seconds += time.perf_counter() - t0
        return self._pc

    def _solve(self, apply, b, n, pc):
        """GMRES on (I - dt S* L S J) d = b (``apply``: the operator on flat arrays), started
        from P^{-1} b and right-preconditioned by ``pc`` (A P^{-1} y = b, d = P^{-1} y: the
        residuals it sees are the true ones) or, without one, started from b. Returns
        (d, info, iterations, relative residual ||b - A d|| / ||b||): info 0 when the
        tolerance was reached."""
        import numpy as np
        from scipy.sparse.linalg import LinearOperator, gmres
        count = [0]

        def tick(_):
            count[0] += 1
        if pc is None:
            op = LinearOperator((n, n), matvec=apply, dtype=np.float64)
            y = b.copy()
        else:
            op = LinearOperator((n, n), matvec=lambda v: apply(pc.solve(v)), dtype=np.float64)
            y = b.copy()
        # restart cycles of at most 50 inner iterations, the true residual checked after each,
        # until the tolerance or ib.krylov_max_iterations inner iterations (a cycle may end
        # early on its own residual estimate: scipy's maxiter, which counts cycles, would then
        # cap the iterations far below the option)
        bnorm = float(np.linalg.norm(b))
        info, residual = 1, 1.0
        while count[0] < self.max_iterations:
            before = count[0]
            y, _ = gmres(op, b, x0=y, rtol=self.tolerance, atol=0.0,
                         restart=min(self.max_iterations - before, 50), maxiter=1,
                         callback=tick, callback_type="pr_norm")
            residual = float(np.linalg.norm(b - op.matvec(y))) / bnorm
            if residual <= self.tolerance:
                info = 0
                break
            if count[0] == before:      # no progress: the residual is at its floor
                break
        d = y if pc is None else pc.solve(y)
        return d, info, count[0], residual

    def step(self, solver, coupling, structures) -> None:
        import numpy as np

        from .errors import SimulationError

        if structures is None or structures.n_markers == 0:
            solver.step(None, want_velocity=False)
            return
        dt, t = solver.dt, solver.t
        X = structures.X
        n = X.size
        st = coupling.stencil(X)
        F0 = structures.forces(X, t).copy()
        h_step = self.JACOBIAN_STEP * coupling.grid.h

        def jv(v):
            m = float(np.max(np.abs(v)))
            if m == 0.0:
                return np.zeros_like(v)
            e = h_step / m
            Fp = structures.forces(X + e * v, t).copy()
            return (Fp - structures.forces(X - e * v, t)) / (2.0 * e)

        def apply(flat):
            self.applications += 1
            v = flat.reshape(X.shape)
            g = coupling.spread(X, jv(v), stencil=st)
            r = coupling.interpolate(solver.force_response(g), X, stencil=st)
            return (v - dt * r).ravel()

        f0 = coupling.spread(X, F0, stencil=st)
        b = (dt * coupling.interpolate(solver.preview_velocity(f0), X, stencil=st)).ravel()
        bnorm = float(np.linalg.norm(b))
        if bnorm == 0.0:
            d = np.zeros(n)
            self.last_iterations, self.last_residual = 0, 0.0
        else:
            pc = self._preconditioner(solver, coupling, structures, X, st, t, dt, h_step)
            d, info, count, residual = self._solve(apply, b, n, pc)
            last = count
            if info != 0 and pc is not None and not self._fresh:
                # a preconditioner assembled steps ago may be what failed: once more, fresh
                self._stale = True
                pc = self._preconditioner(solver, coupling, structures, X, st, t, dt, h_step)
                d, info, last, residual = self._solve(apply, b, n, pc)
                count += last
            if pc is not None:
                if self._fresh:
                    self._base_iterations = last
                elif last > self.REFRESH_GROWTH * self._base_iterations + self.REFRESH_SLACK:
                    self._stale = True
            self.last_iterations = count
            self.last_residual = residual
            if info != 0 or not np.all(np.isfinite(d)):
                raise SimulationError(
                    f"implicit IB step: GMRES did not reach ib.krylov_tolerance = "
                    f"{self.tolerance:.3g} in {self.last_iterations} iterations (relative residual "
                    f"{self.last_residual:.3g}); raise ib.krylov_max_iterations, raise "
                    f"ib.krylov_tolerance (the residual cannot fall below the differenced "
                    f"Jacobian's round-off, about 2e-10 at dt = 1e-6 s for the seed's red cell) "
                    f"or reduce time.dt")
        D = d.reshape(X.shape)
        G = F0 + jv(D)
        f = coupling.spread(X, G, stencil=st)
        solver.step(f, want_velocity=True)
        U = coupling.interpolate(solver.velocity(), X, stencil=st)
        structures.U = U
        structures.X = coupling.advance(X, U, dt, out=_own(X))
        self.steps += 1
