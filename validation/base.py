"""What a validation case or a benchmark is built from.

A case module (``validation/cases/<name>.py``) defines

* ``Options``: a frozen dataclass made with :func:`options`, one field per command-line flag
  (field ``t_end`` is the flag ``--t-end``), a docstring under each field giving its unit and
  default;
* ``run(options) -> dict``: the JSON-ready result;
* ``summary(result) -> list[str]``: the lines ``ibframe validate`` prints;
* ``figure(result, path) -> list[Path]``: the PNGs it writes (``path``: the main one);
* ``CASE = Case(name, description, Options, run, summary, figure)``: what its entry point in the
  ``ibframe.validation`` group names.

A benchmark module (``validation/bench/<name>.py``) defines ``Options``, ``run(options) -> dict``
and ``BENCHMARK = Benchmark(name, description, Options, run)`` (group ``ibframe.benchmarks``).

The field types below take a value as the command line gives it (a string: ``"16,32,64"``,
``"3 ms"``, ``"true"``) or as Python code does (``(16, 32, 64)``, ``3e-3``, ``True``); a time
written without a unit is in seconds. :meth:`Case.parse` turns a bad value or an unknown flag
into one :class:`OptionError` line that names the flag and what is allowed.
"""
from __future__ import annotations

import dataclasses
import math
import numbers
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


def Real(*, gt=None, ge=None, lt=None, le=None):
    """A finite dimensionless number with bounds."""
    what = "a number" + (f" {_bounds(gt, ge, lt, le)}" if _bounds(gt, ge, lt, le) else "")

    def _v(v):
        x = _to_float(v)
        if x is None or not _inside(x, gt, ge, lt, le):
            _fail(what)
        return x

    return Annotated[float, BeforeValidator(_v)]


def _number_list(convert, kind: str, what: str, gt, ge):
    """A non-empty tuple of ``convert``-ed items within the bounds, or 'must be <what>'."""

    def _v(v):
        items = _items(v)
        xs = [convert(i) for i in items] if items else None
        if not xs or any(x is None or not _inside(x, gt, ge, None, None) for x in xs):
            _fail(what)
        return tuple(xs)

    return Annotated[tuple[kind, ...], BeforeValidator(_v)]


def Integers(*, gt=None, ge=None, example: str = "16,32,64"):
    """A non-empty tuple of whole numbers, written ``16,32,64`` on the command line."""
    return _number_list(_to_int, int, f"comma-separated whole numbers "
                        f"{_bounds(gt, ge, None, None)}, e.g. {example}", gt, ge)


def Reals(*, gt=None, ge=None, unit: str = "", example: str = "1,2"):
    """A non-empty tuple of finite numbers (in ``unit``, written without it)."""
    return _number_list(_to_float, float, f"comma-separated numbers "
                        f"{_bounds(gt, ge, None, None, unit)}, e.g. {example}", gt, ge)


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


def Switch():
    """A yes/no value: ``true``/``false`` (also yes/no, on/off, 1/0) or a Python bool."""

    def _v(v):
        if isinstance(v, bool):
            return v
        s = str(v).strip().lower() if isinstance(v, (str, int)) else None
        if s in _TRUE:
            return True
        if s in _FALSE:
            return False
        _fail("true or false")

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
    """Default of a ``schemes`` field: every registered IB time scheme, in registration order."""
    from ibframe.stepping import available_schemes
    return tuple(available_schemes())


# ---------------------------------------------------------------------------------------------
# Parsing and help
# ---------------------------------------------------------------------------------------------

def field_names(cls) -> list[str]:
    return [f.name for f in dataclasses.fields(cls)]


def _shown(v) -> str:
    return repr(v) if isinstance(v, str) else str(v)


def parse_options(cls, values: Mapping[str, Any], kind: str = "case"):
    """``cls(**values)``, with an unknown name or a bad value raised as one OptionError line."""
    names = field_names(cls)
    for k in values:
        if k not in names:
            raise OptionError(f"{flag(k)} is not an option of this {kind} (it takes: "
                              f"{', '.join(flag(n) for n in names) or 'none'})")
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
    kind: ClassVar[str] = "case"

    def parse(self, values: Mapping[str, Any]):
        """Options from flag values (field name -> string or value); raises OptionError."""
        return parse_options(self.options, values, self.kind)

    def usage(self) -> list[str]:
        return option_usage(self.options)


@dataclasses.dataclass(frozen=True)
class Benchmark:
    """A benchmark as the registry holds it: its result is printed and written as JSON."""

    name: str
    description: str
    options: type
    run: Callable[[Any], dict]
    kind: ClassVar[str] = "benchmark"

    def parse(self, values: Mapping[str, Any]):
        return parse_options(self.options, values, self.kind)

    def usage(self) -> list[str]:
        return option_usage(self.options)
