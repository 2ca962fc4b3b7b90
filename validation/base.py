"""What a validation case or a benchmark is built from.

A case module (``validation/cases/<name>.py``) defines

* ``Options``: a frozen dataclass made with :func:`options`, one field per command-line flag
  (field ``t_end`` is the flag ``--t-end``), a docstring under each field giving its unit and
  default;
* ``run(options) -> dict``: the JSON-ready result; it runs each simulation with
  :func:`run_sim` (and may announce its total work with :func:`plan_steps`), so that
  :meth:`Case.execute` can show one progress bar over the whole case, while ``run`` called from
  Python stays silent;
* ``summary(result) -> list[str]``: the lines ``ibframe validate`` prints;
* ``figure(result, path) -> list[Path]``: the PNGs it writes (``path``: the main one);
* optionally ``check(options)``: raises :class:`OptionError` for values that pass the field
  types but that the case cannot run (a grid the solver refuses, a tau whose Mach number is
  too high on the coarsest grid, ...), before any work;
* ``CASE = Case(name, description, Options, run, summary, figure[, check])``: what its entry
  point in the ``ibframe.validation`` group names.

A benchmark module (``validation/bench/<name>.py``) defines ``Options``, ``run(options) -> dict``
and ``BENCHMARK = Benchmark(name, description, Options, run[, check])`` (group
``ibframe.benchmarks``); its result carries the other processes' load around its timed part
(:class:`LoadRecord`: ``load``, ``trusted``, ``warning``).

The field types below take a value as the command line gives it (a string: ``"16,32,64"``,
``"3 ms"``, ``"true"``) or as Python code does (``(16, 32, 64)``, ``3e-3``, ``True``); a time
written without a unit is in seconds. :meth:`Case.parse` turns a bad value, an unknown flag or
a refusal of ``check`` into one :class:`OptionError` line that names the flag and what is
allowed.

What the command line calls: ``opts = case.parse(values)`` (OptionError -> ``error: validate
CASE: <message>``, exit 2), then ``result = case.execute(opts, progress=not no_progress)``; for
a benchmark ``bench.parse(values)`` and ``bench.run(opts)`` (or ``bench.execute(opts)``, the
same: a benchmark shows no bar).
"""
from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import json
import math
import numbers
import sys
import time
from pathlib import Path
from typing import Annotated, Any, Callable, ClassVar, Mapping, Optional

from pydantic import BeforeValidator, ConfigDict, ValidationError
from pydantic.dataclasses import dataclass as _pyd_dataclass
from pydantic_core import PydanticCustomError

from ibframe.errors import IbframeError
from ibframe.units import UnitError, parse_quantity

_CONFIG = ConfigDict(extra="forbid", use_attribute_docstrings=True, strict=False)


class OptionError(IbframeError, ValueError):
    """An option of a case or benchmark is unknown or out of range (message: one line that
    names the flag and what is allowed)."""


def options(cls):
    """Class decorator: a frozen, validated options dataclass (fields documented by docstrings)."""
    return _pyd_dataclass(frozen=True, config=_CONFIG)(cls)


def flag(name: str) -> str:
    """Command-line flag of an options field: ``t_end`` -> ``--t-end``."""
    return "--" + name.replace("_", "-")


# ---------------------------------------------------------------------------------------------
# Field types (each error is "must be <what is allowed>")
# ---------------------------------------------------------------------------------------------

def _fail(what: str):
    raise PydanticCustomError("option", "must be {what}", {"what": what})


def _bounds(gt, ge, lt, le, unit: str = "") -> str:
    u = f" {unit}" if unit else ""
    parts = [f"{op} {b:g}{u}" for op, b in ((">", gt), (">=", ge), ("<", lt), ("<=", le))
             if b is not None]
    return " and ".join(parts)


def _inside(x: float, gt, ge, lt, le) -> bool:
    return ((gt is None or x > gt) and (ge is None or x >= ge) and (lt is None or x < lt)
            and (le is None or x <= le))


def _to_int(v) -> "int | None":
    if isinstance(v, bool):
        return None
    if isinstance(v, str):
        try:
            return int(v.strip())
        except ValueError:
            return None
    if isinstance(v, numbers.Integral):
        return int(v)
    if isinstance(v, numbers.Real) and float(v).is_integer():
        return int(v)
    return None


def _to_float(v) -> "float | None":
    if isinstance(v, bool):
        return None
    if isinstance(v, str):
        try:
            x = float(v.strip())
        except ValueError:
            return None
    elif isinstance(v, numbers.Real):
        x = float(v)
    else:
        return None
    return x if math.isfinite(x) else None


def _items(v) -> "list | None":
    if isinstance(v, str):
        parts = [p.strip() for p in v.split(",")]
        return parts if all(parts) else None
    if isinstance(v, (list, tuple)):
        return list(v)
    return None


def Integer(*, gt=None, ge=None, lt=None, le=None, none: bool = False):
    """A whole number with bounds; ``none=True`` also takes None (for 'automatic')."""
    what = "a whole number" + (f" {_bounds(gt, ge, lt, le)}" if _bounds(gt, ge, lt, le) else "")

    def _v(v):
        if v is None and none:
            return None
        x = _to_int(v)
        if x is None or not _inside(x, gt, ge, lt, le):
            _fail(what)
        return x

    return Annotated[Optional[int] if none else int, BeforeValidator(_v)]


def Real(*, gt=None, ge=None, lt=None, le=None, what: "str | None" = None):
    """A finite dimensionless number with bounds; ``what``: the allowed values in words (default
    'a number > ...')."""
    what = what or ("a number" + (f" {_bounds(gt, ge, lt, le)}" if _bounds(gt, ge, lt, le)
                                  else ""))

    def _v(v):
        x = _to_float(v)
        if x is None or not _inside(x, gt, ge, lt, le):
            _fail(what)
        return x

    return Annotated[float, BeforeValidator(_v)]


_COUNT_WORDS = {2: "two", 3: "three", 4: "four"}


def _number_list(convert, kind: str, what: str, example: str, gt, ge, at_least: int = 1,
                 purpose: str = "", distinct: bool = True):
    """A tuple of ``convert``-ed items within the bounds, each once (unless not ``distinct``),
    at least ``at_least`` of them (``purpose``: what they are for, named in the error), or
    'must be <what>, e.g. <example>'."""

    def _v(v):
        items = _items(v)
        xs = [convert(i) for i in items] if items else None
        if not xs or any(x is None or not _inside(x, gt, ge, None, None) for x in xs):
            _fail(f"{what}, e.g. {example}")
        if distinct:
            dup = next((x for i, x in enumerate(xs) if x in xs[:i]), None)
            if dup is not None:
                _fail(f"{what}, each once ({dup:g} is repeated), e.g. {example}")
        if len(xs) < at_least:
            _fail(f"at least {_COUNT_WORDS.get(at_least, at_least)} {purpose} ({what}, e.g. "
                  f"{example})")
        return tuple(xs)

    return Annotated[tuple[kind, ...], BeforeValidator(_v)]


def Integers(*, gt=None, ge=None, example: str = "16,32,64", at_least: int = 1,
             purpose: str = "values", distinct: bool = True):
    """A tuple of whole numbers, written ``16,32,64`` on the command line, each once (unless
    not ``distinct``), at least ``at_least`` of them (e.g. 2 for an observed order, ``purpose``
    = 'resolutions for an observed order': the words of the error)."""
    return _number_list(_to_int, int, f"comma-separated whole numbers "
                        f"{_bounds(gt, ge, None, None)}", example, gt, ge, at_least, purpose,
                        distinct)


def Reals(*, gt=None, ge=None, unit: str = "", example: str = "1,2", at_least: int = 1,
          purpose: str = "values", distinct: bool = True):
    """A tuple of finite numbers (in ``unit``, written without it), each once (unless not
    ``distinct``), at least ``at_least`` of them."""
    return _number_list(_to_float, float, f"comma-separated numbers "
                        f"{_bounds(gt, ge, None, None, unit)}", example, gt, ge, at_least,
                        purpose, distinct)


def Threads():
    """A thread count: 0 (automatic: the cores other processes leave free now,
    :func:`ibframe.threads.auto_threads`) or 1 to this machine's cores
    (:func:`ibframe.threads.cores`)."""

    def _v(v):
        from ibframe.threads import cores
        n = cores()
        x = _to_int(v)
        if x is None or not 0 <= x <= n:
            _fail(f"a whole number from 0 (automatic) to {n} (this machine's cores)")
        return x

    return Annotated[int, BeforeValidator(_v)]


def Time(*, gt=None, ge=None, lt=None, le=None):
    """A time in seconds: ``"3 ms"`` (any time unit), ``"3e-3"`` or ``3e-3`` (seconds)."""
    bounds = _bounds(gt, ge, lt, le, "s")

    def _v(v):
        x = _to_float(v)
        if x is None:
            if not isinstance(v, str):
                _fail("a time, e.g. '3 ms' or 3e-3 (seconds)")
            try:
                x = parse_quantity(v, "time")
            except UnitError:
                _fail(f"a time{' ' + bounds if bounds else ''}, e.g. '3 ms' or 3e-3 (seconds)")
        if not _inside(x, gt, ge, lt, le):
            _fail(bounds)
        return x

    return Annotated[float, BeforeValidator(_v)]


def OutputPath():
    """A file path to write (text; its folder is made when needed), or None: not given."""

    def _v(v):
        if v is None:
            return None
        if not isinstance(v, str) or not v.strip():
            _fail("a file path")
        p = Path(v.strip()).resolve()
        up = next(a for a in (p.parent, *p.parent.parents) if a.exists())
        if p.is_dir() or not up.is_dir():
            _fail(f"a file path whose folder can be made ({str(up)!r} is "
                  f"{'a folder' if p.is_dir() else 'a file'})")
        return v.strip()

    return Annotated[Optional[str], BeforeValidator(_v)]


class RunRows:
    """The finished runs of a many-run case, kept in a JSON-lines file as each one ends (one
    line: ``{"key": ..., "row": ...}``), so that a case killed after hours keeps what it
    measured, and a rerun with the same file reads those runs back instead of repeating them.

    ``key``: a JSON-ready dict of every setting the run's answer depends on (a run is reused
    only when its key is equal). ``path`` None: nothing is kept (every run is made). The file
    is read again on every miss, so two processes given the same file (each with the runs in
    its own order) share the work instead of repeating it.

    ``added``: settings added to the key after rows were kept, with their defaults (name ->
    value). An entry of that name holding that value is left out of the key when it is
    compared, at any depth, so the rows of a file written before the setting existed (which ran
    at its default) are still read back; a run at another value is not matched to them."""

    def __init__(self, path: "str | None", added: "dict | None" = None):
        self.path = Path(path) if path else None
        self.added = dict(added or {})
        self._done: dict[str, dict] = {}
        self.reused = 0
        self._read()

    def _read(self) -> None:
        if self.path is None or not self.path.exists():
            return
        for line in self.path.read_text().splitlines():
            if line.strip():
                try:
                    d = json.loads(line)
                    self._done[self._text(d["key"], context=False)] = d["row"]
                except (ValueError, KeyError, TypeError):
                    continue        # a line cut short by a kill: that run is made again

    def _text(self, key, context: bool = True) -> str:
        """The key as text; ``context``: with the scene overrides in force (not for keys read
        back from the file, which hold their own)."""
        from ibframe.cli import _plain
        if context:
            key = self._with_overrides(key)
        return json.dumps(self._strip(_plain(key)), sort_keys=True)

    @staticmethod
    def _with_overrides(key):
        """The key with the scene overrides in force (``--set``: :func:`ibframe.scene.
        scene_overrides`), which change every run's answer; none: the key as it is."""
        from ibframe.scene import _CONTEXT_OVERRIDES
        ov = [o for o in _CONTEXT_OVERRIDES.get()
              if o.partition("=")[0].strip() not in CAPTURED_OVERRIDES]
        return {**key, "scene_overrides": ov} if ov and isinstance(key, dict) else key

    def _strip(self, key):
        if isinstance(key, dict):
            return {k: self._strip(v) for k, v in key.items()
                    if not (k in self.added and v == self.added[k])}
        if isinstance(key, list):
            return [self._strip(v) for v in key]
        return key

    def get(self, key) -> "dict | None":
        """The kept row of the run with this key, or None."""
        row = self._done.get(self._text(key))
        if row is None:
            self._read()        # another process sharing the file may have made it since
            row = self._done.get(self._text(key))
        if row is not None:
            self.reused += 1
        return row

    def put(self, key, row: dict) -> dict:
        """Keep ``row`` (appended to the file at once, flushed); returns it."""
        from ibframe.cli import _plain
        self._done[self._text(key)] = row
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            with open(self.path, "a") as f:
                f.write(json.dumps({"key": _plain(self._with_overrides(key)),
                                    "row": _plain(row)}) + "\n")
                f.flush()
        return row


def _former_defaults() -> dict:
    """{(solver, key): the value a scene without the key ran at} over the registered solvers
    (``FluidSolver.former_defaults``: options whose default changed after they existed)."""
    from ibframe.registry import available_solvers, get_solver
    return {(name, k): v for name in available_solvers()
            for k, v in get_solver(name).former_defaults.items()}


#: scene overrides whose effect a kept run's key already holds (:func:`solver_settings`), so
#: they do not also enter it as an override
CAPTURED_OVERRIDES = {f"{name}.{k}" for name, k in _former_defaults()}

#: :class:`RunRows` ``added`` for :func:`solver_settings`: rows kept before such an option
#: existed ran at its former default (the FFT solver: the collocated grid, until 2026-12-24)
SOLVER_SETTINGS_ADDED = {f"{name}_{k}": v for (name, k), v in _former_defaults().items()}


def solver_settings(solver: str) -> dict:
    """The solver's options whose default changed (``FluidSolver.former_defaults``) as the scenes
    built now get them (``--set`` included), keyed ``SOLVER_KEY``: {"fftns_grid": ...} on the
    FFT solver (rows kept before, which lack the entry, are read back as runs at the former
    default, with ``added`` = :data:`SOLVER_SETTINGS_ADDED`), {} otherwise. They change a kept
    run's answer but are not a case option. For the keys of :class:`RunRows`."""
    keys = [k for (name, k) in _former_defaults() if name == solver]
    if not keys:
        return {}
    from ibframe.scene import load_scene
    raw = {"solver": solver, "fluid": {"viscosity": "1 cP"},
           "domain": {"length": "8 um", "width": "8 um", "h": "1 um", "y_boundary": "periodic"},
           "time": {"dt": "1e-7 s", "duration": "1e-6 s"}}
    options = load_scene(raw).solver_options
    return {f"{solver}_{k}": getattr(options, k) for k in keys}


def Choice(*values: str):
    """One of a fixed set of words."""
    what = "one of " + ", ".join(repr(s) for s in values)

    def _v(v):
        if not isinstance(v, str) or v.strip() not in values:
            _fail(what)
        return v.strip()

    return Annotated[str, BeforeValidator(_v)]


_TRUE = {"true", "yes", "on", "1"}
_FALSE = {"false", "no", "off", "0"}


def _is_switch(annotation) -> bool:
    meta = getattr(annotation, "__metadata__", ())
    return any(getattr(getattr(m, "func", None), "switch", False) for m in meta)


def Switch():
    """A yes/no value: ``true``/``false`` (also yes/no, on/off, 1/0) or a Python bool; on the
    command line the flag alone (``--quick``) means true."""

    def _v(v):
        if isinstance(v, bool):
            return v
        s = str(v).strip().lower() if isinstance(v, (str, int)) else None
        if s in _TRUE:
            return True
        if s in _FALSE:
            return False
        _fail("true or false")

    _v.switch = True

    return Annotated[bool, BeforeValidator(_v)]


def SolverName():
    """The name of a registered fluid solver (``ibframe.registry.available_solvers()``)."""

    def _v(v):
        from ibframe.registry import available_solvers
        names = available_solvers()
        if not isinstance(v, str) or v.strip() not in names:
            _fail("a registered solver: " + ", ".join(names))
        return v.strip()

    return Annotated[str, BeforeValidator(_v)]


def _word_list(v, names, what: str) -> tuple:
    items = _items(v)
    if not items or not all(isinstance(s, str) and s.strip() in names for s in items):
        _fail(f"comma-separated {what} from: " + ", ".join(names))
    return tuple(dict.fromkeys(s.strip() for s in items))


def SolverNames():
    """Names of registered fluid solvers, written ``a,b``; one named twice is run once."""

    def _v(v):
        from ibframe.registry import available_solvers
        return _word_list(v, available_solvers(), "solvers")

    return Annotated[tuple[str, ...], BeforeValidator(_v)]


def Choices(*values: str):
    """Some of ``values``, written ``a,b``; one named twice is taken once."""
    return Annotated[tuple[str, ...], BeforeValidator(lambda v: _word_list(v, values, "names"))]


#: former names of IB time schemes, read as the current ones (the scene loader does the same:
#: ``ibframe.scene``'s ``ib.scheme``)
FORMER_SCHEME_NAMES = {"seed": "explicit"}


def SchemeNames():
    """Names of registered IB time schemes (``ibframe.stepping.available_schemes()``), written
    ``a,b`` on the command line; a former name (:data:`FORMER_SCHEME_NAMES`) is read as the
    current one, and a scheme named twice is run once."""

    def _v(v):
        from ibframe.stepping import available_schemes
        names = available_schemes()
        items = _items(v)
        if not items or not all(isinstance(s, str) for s in items):
            _fail("comma-separated IB schemes from: " + ", ".join(names))
        chosen = [FORMER_SCHEME_NAMES.get(s.strip(), s.strip()) for s in items]
        if any(s not in names for s in chosen):
            _fail("comma-separated IB schemes from: " + ", ".join(names))
        return tuple(dict.fromkeys(chosen))

    return Annotated[tuple[str, ...], BeforeValidator(_v)]


def all_schemes() -> tuple[str, ...]:
    """Default of a ``schemes`` field: every registered IB time scheme that runs on every solver,
    in registration order (one that needs a fluid step linear in the force, ``implicit``, is
    asked for by name)."""
    from ibframe.stepping import available_schemes, needs_linear_fluid
    return tuple(s for s in available_schemes() if not needs_linear_fluid(s))


# ---------------------------------------------------------------------------------------------
# Parsing and help
# ---------------------------------------------------------------------------------------------

def field_names(cls) -> list[str]:
    return [f.name for f in dataclasses.fields(cls)]


def _shown(v) -> str:
    return repr(v) if isinstance(v, str) else str(v)


def parse_options(cls, values: Mapping[str, Any], kind: str = "case"):
    """``cls(**values)``, with an unknown name or a bad value raised as one OptionError line."""
    from ibframe.cli import BareFlag

    names = field_names(cls)
    for k in values:
        if k not in names:
            raise OptionError(f"{flag(k)} is not an option of this {kind} (it takes: "
                              f"{', '.join(flag(n) for n in names) or 'none'})")
    import typing
    hints = typing.get_type_hints(cls, include_extras=True)
    switches = {n for n in names if _is_switch(hints.get(n))}
    for k, v in values.items():
        if isinstance(v, BareFlag) and k not in switches:
            raise OptionError(f"{flag(k)} needs a value")
    try:
        return cls(**values)
    except ValidationError as exc:
        errs = exc.errors(include_url=False)
        errs.sort(key=lambda e: e["type"] != "option")
        e = errs[0]
        name = str(e["loc"][0]) if e["loc"] else "?"
        inp = values.get(name, e.get("input"))
        if e["type"] == "option":
            raise OptionError(f"{flag(name)} {e['msg']}, got {_shown(inp)}") from None
        raise OptionError(f"{flag(name)} = {_shown(inp)}: {e['msg']}") from None


def option_usage(cls) -> list[str]:
    """One line per option: flag, default, description (the field's docstring, from the class
    that declares it: pydantic reads docstrings only from a class's own source)."""
    out = []
    for f in dataclasses.fields(cls):
        doc = next((d for k in cls.__mro__
                    if (d := getattr(getattr(k, "__pydantic_fields__", {}).get(f.name),
                                     "description", None))), "")
        doc = " ".join(doc.split())
        out.append(f"  {flag(f.name):22s} {doc}")
    return out


@dataclasses.dataclass(frozen=True)
class Case:
    """A validation case as the registry holds it (see the module docstring)."""

    name: str
    description: str
    """One line, shown by ``ibframe validate --list``."""
    options: type
    run: Callable[[Any], dict]
    summary: Callable[[dict], list]
    figure: Callable[[dict, Any], list]
    check: Optional[Callable[[Any], None]] = None
    """``check(options)``: raises OptionError for a combination of values the case cannot run
    (e.g. a grid the solver refuses), before any work; None: the field types say it all."""
    kind: ClassVar[str] = "case"

    def parse(self, values: Mapping[str, Any]):
        """Options from flag values (field name -> string or value), checked by the field types
        and by :attr:`check`; raises OptionError (one line naming the flag)."""
        opts = parse_options(self.options, values, self.kind)
        if self.check is not None:
            self.check(opts)
        return opts

    def usage(self) -> list[str]:
        return option_usage(self.options)

    def execute(self, options, progress: bool = True) -> dict:
        """``run(options)`` with one progress bar (tqdm, on stderr) over the whole case when
        ``progress``: what ``ibframe validate`` calls. ``run`` called directly is silent."""
        if not progress:
            return self.run(options)
        with case_progress(self.name):
            return self.run(options)


@dataclasses.dataclass(frozen=True)
class Benchmark:
    """A benchmark as the registry holds it: its result is printed and written as JSON."""

    name: str
    description: str
    options: type
    run: Callable[[Any], dict]
    check: Optional[Callable[[Any], None]] = None
    """As :attr:`Case.check`."""
    kind: ClassVar[str] = "benchmark"

    def parse(self, values: Mapping[str, Any]):
        opts = parse_options(self.options, values, self.kind)
        if self.check is not None:
            self.check(opts)
        return opts

    def usage(self) -> list[str]:
        return option_usage(self.options)

    def execute(self, options, progress: bool = False) -> dict:
        """``run(options)``. A benchmark shows no progress bar whatever ``progress`` says (the
        bar's own work would be timed); the argument is there so the CLI treats both alike."""
        return self.run(options)


# ---------------------------------------------------------------------------------------------
# Progress of a case: one bar over all its runs
# ---------------------------------------------------------------------------------------------

class Progress:
    """One tqdm bar (on stderr) over a case's work, counted in time steps.

    A case says what it will do with :func:`plan_steps` (its total, where it is known before;
    a run that was not planned grows the total when it starts), and runs each simulation with
    :func:`run_sim`, which moves the bar while it runs (every 0.2 s of wall time) and names the
    run in the bar's description (``"poiseuille lbm n=32"``). A run that ends early (a
    stability trial found unstable) counts as all its planned steps, so the bar ends at its
    total.
    """

    def __init__(self, name: str, file=None):
        from tqdm import tqdm
        self.name = name
        self.bar = tqdm(total=0, unit="step", desc=name, file=file if file is not None
                        else sys.stderr, dynamic_ncols=True, mininterval=0.2, leave=True)

    def plan(self, steps: int) -> None:
        """Add ``steps`` (may be negative: planned work the case will not do) to the total."""
        self.bar.total = max(self.bar.n, self.bar.total + int(steps))
        self.bar.refresh()

    def to(self, count: int) -> None:
        """Move the bar to ``count`` steps done (never backwards)."""
        if count > self.bar.n:
            self.bar.update(count - self.bar.n)

    def begin(self, label: str, steps: int) -> int:
        """A run of ``steps`` starts: name it, grow the total if the plan did not cover it;
        returns the count the run starts from."""
        start = self.bar.n
        if start + steps > self.bar.total:
            self.bar.total = start + steps
        self.bar.set_description(f"{self.name} {label}", refresh=True)
        return start

    def close(self) -> None:
        self.bar.close()


_PROGRESS: contextvars.ContextVar = contextvars.ContextVar("ibframe_validation_progress",
                                                           default=None)


@contextlib.contextmanager
def case_progress(name: str, file=None):
    """Within this block, :func:`run_sim` and :func:`plan_steps` drive one :class:`Progress`
    bar named ``name`` (yielded); outside any such block they show nothing."""
    p = Progress(name, file)
    token = _PROGRESS.set(p)
    try:
        yield p
    finally:
        _PROGRESS.reset(token)
        p.close()


def plan_steps(steps: int) -> None:
    """Tell the progress bar (if one is shown) that the case will take ``steps`` more steps."""
    p = _PROGRESS.get()
    if p is not None:
        p.plan(steps)


def sim_steps(sim, duration: "float | None" = None, until: "float | None" = None) -> int:
    """The steps ``sim.run(duration=..., until=...)`` will take: the rule of
    :meth:`ibframe.simulation.Simulation.run` (rounded up to whole steps, at least one)."""
    return max(0, sim.end_step(duration, until) - sim.solver.step_count)


def scene_steps(scene) -> int:
    """Steps of a whole run of ``scene`` (time.duration / time.dt, rounded up, at least one:
    :func:`ibframe.scene.steps_of`)."""
    from ibframe.scene import steps_of
    return steps_of(scene)[0]


def run_sim(sim, label: "str | None" = None, **run_kwargs):
    """``sim.run(progress=False, output=False, **run_kwargs)`` (run_kwargs: duration / until),
    moving the case's progress bar when one is shown (:func:`case_progress`); ``label`` names
    the run in the bar (default: the scene's name)."""
    p = _PROGRESS.get()
    if p is None:
        return sim.run(progress=False, output=False, **run_kwargs)
    from ibframe.errors import SimulationError
    from ibframe.simulation import Interrupted, WallTimeInterval
    n = sim_steps(sim, run_kwargs.get("duration"), run_kwargs.get("until"))
    base = p.begin(label or sim.scene.name, n)
    first = sim.solver.step_count
    name = sim.add_callback(lambda s: p.to(base + s.solver.step_count - first),
                            WallTimeInterval(0.2), "validation_progress")
    try:
        res = sim.run(progress=False, output=False, **run_kwargs)
    except Interrupted:
        raise                  # Ctrl-C / SIGTERM: the bar stays where the work stopped
    except SimulationError:
        p.to(base + n)         # a blow-up (a stability trial's result): the run is over
        raise
    finally:
        sim.remove_callback(name)
    p.to(base + n)
    return res


# ---------------------------------------------------------------------------------------------
# Benchmarks: the machine's load beside a timing
# ---------------------------------------------------------------------------------------------

#: other processes may keep at most this many cores busy (before or during the timed part) for
#: a benchmark's figure to be trusted
TRUSTED_OTHER_CORES = 0.25


class LoadRecord:
    """The load of other processes around a benchmark's timed part.

    Create it just before the timed part (it measures the other processes' load over 0.2 s,
    this process idle: :func:`ibframe.threads.busy_elsewhere`), call :meth:`start` where the
    timed part starts and :meth:`stop` where it ends (a :class:`ibframe.threads.LoadMeter`
    between the two: cores kept busy by other processes, averaged over the timed part), then
    ``result.update(record.fields())``.
    """

    #: the shortest reading [s] of the load during the timed part: the kernel counts CPU time
    #: in ticks of 10 ms per core, so a shorter window reads noise (measured: 9.4 "other
    #: cores" on 2 over a 1 ms timed part); a shorter timed part is read over this window,
    #: the rest of it idle (this process's own CPU time is not counted either way)
    MIN_WINDOW_S = 0.2

    def __init__(self, sample_s: float = 0.2):
        from ibframe.threads import busy_elsewhere, cores
        self.cores = int(cores())
        self.before = min(float(self.cores), float(busy_elsewhere(sample_s, fresh=True)))
        self.during = None
        self.window = None
        self._meter = None
        self._t0 = None

    def start(self) -> None:
        from ibframe.threads import LoadMeter
        self._meter = LoadMeter()
        self._t0 = time.perf_counter()

    def stop(self) -> None:
        elapsed = time.perf_counter() - self._t0
        if elapsed < self.MIN_WINDOW_S:
            time.sleep(self.MIN_WINDOW_S - elapsed)
        self.window = max(elapsed, self.MIN_WINDOW_S)
        self.during = min(float(self.cores), float(self._meter.other_cores()))

    def fields(self) -> dict:
        """``load`` (cores, other_cores_before, other_cores_during, loadavg_1min,
        during_window_s), ``trusted`` and, when not trusted, ``warning``: see
        :func:`load_fields`."""
        out = load_fields(self.cores, self.before, self.during)
        out["load"]["during_window_s"] = self.window
        return out


def load_fields(cores: int, before: float, during: "float | None") -> dict:
    """The load fields of a benchmark's result: ``trusted`` is false when other processes kept
    more than :data:`TRUSTED_OTHER_CORES` cores busy just before or during the timed part, and
    then ``warning`` says so in one sentence."""
    import os
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    during_v = float("nan") if during is None else float(during)
    trusted = bool(before <= TRUSTED_OTHER_CORES and during is not None
                   and during <= TRUSTED_OTHER_CORES)
    out = {"load": {"cores": int(cores), "other_cores_before": float(before),
                    "other_cores_during": during_v, "loadavg_1min": float(load)},
           "trusted": trusted}
    if not trusted:
        out["warning"] = (f"measured beside other work: other processes kept {before:.2f} of "
                          f"{cores} cores busy just before the timed part and {during_v:.2f} "
                          f"during it (more than {TRUSTED_OTHER_CORES:g}), so this figure is "
                          f"slower than the machine can do and is not to be trusted")
    return out
