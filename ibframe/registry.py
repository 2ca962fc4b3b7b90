"""The one bridge between the core and everything it does not import: solvers, structures,
validation cases and benchmarks.

``ibframe`` never imports ``solvers``, ``structures`` or ``validation`` directly. Each kind of
plug-in is a *group*: its members are declared as entry points (pyproject.toml) under the
group's name, or registered explicitly with :func:`register` (tests, plug-ins that are not
installed); an explicit registration takes precedence over an entry point of the same name.

=====================  ===============================  ========================================
group                  what a member is                  used by
=====================  ===============================  ========================================
``ibframe.solvers``    a :class:`~ibframe.fluid.FluidSolver` subclass   scenes (``solver = ...``)
``ibframe.structures`` a structure factory              the model (cells, packing, walls)
``ibframe.validation`` a validation case                ``ibframe validate CASE``
``ibframe.benchmarks`` a benchmark                      ``ibframe bench NAME``
=====================  ===============================  ========================================

What the CLI uses of a case or a benchmark (built with ``validation.base.Case`` / ``Benchmark``):
``name``; ``description`` (one line); ``parse(values: dict[str, str]) -> options`` (flag name
without dashes, '_' for '-' -> the value as typed; raises an IbframeError that names the flag);
``usage() -> list[str]`` (one line per option); ``run(options) -> dict`` (JSON-ready); and for a
case also ``summary(result) -> list[str]`` and ``figure(result, png_path) -> list[Path]``.
"""
from __future__ import annotations

import functools
from importlib import metadata

from .errors import IbframeError, SceneError

SOLVERS = "ibframe.solvers"
STRUCTURES = "ibframe.structures"
#: entry-point group of the validation cases (``ibframe validate CASE``)
CASES = "ibframe.validation"
#: entry-point group of the benchmarks (``ibframe bench NAME``)
BENCHMARKS = "ibframe.benchmarks"

_ENTRIES: dict[str, dict[str, object]] = {}


class RegistryError(IbframeError, LookupError):
    """No object of that name in the group (message: one line with the names available)."""


@functools.lru_cache(maxsize=None)
def _entry_points(group: str) -> dict[str, metadata.EntryPoint]:
    """The group's declared entry points (read once per process: they change only when the
    package is installed again)."""
    return {ep.name: ep for ep in metadata.entry_points(group=group)}


def register(group: str, name: str, obj=None):
    """Register ``obj`` under ``name`` in ``group``; usable as a decorator."""

    def deco(o):
        _ENTRIES.setdefault(group, {})[name] = o
        return o

    return deco(obj) if obj is not None else deco


def unregister(group: str, name: str) -> None:
    """Remove an explicit registration (entry points stay declared; one that was loaded is
    forgotten and loaded again on the next lookup)."""
    _ENTRIES.get(group, {}).pop(name, None)


def available(group: str) -> list[str]:
    """Names known in ``group``: registered explicitly or declared as entry points."""
    return sorted(set(_ENTRIES.get(group, {})) | set(_entry_points(group)))


def lookup(group: str, name: str):
    """The object registered under ``name`` in ``group`` (loads its entry point on first use).

    Raises RegistryError when there is none."""
    reg = _ENTRIES.setdefault(group, {})
    if name not in reg:
        eps = _entry_points(group)
        if name not in eps:
            raise RegistryError(f"unknown name {name!r} in {group} (available: "
                                f"{', '.join(available(group)) or 'none'})")
        reg[name] = eps[name].load()
    return reg[name]


# -- the named forms the core uses ---------------------------------------------------------------

def register_solver(name: str, cls=None):
    """Register a FluidSolver class under ``name``; usable as a decorator."""
    return register(SOLVERS, name, cls)


def unregister_solver(name: str) -> None:
    unregister(SOLVERS, name)


def available_solvers() -> list[str]:
    """Names of all solvers known (registered or declared as entry points)."""
    return available(SOLVERS)


def get_solver(name: str):
    """The FluidSolver class registered under ``name`` (raises SceneError naming the choices)."""
    try:
        return lookup(SOLVERS, name)
    except RegistryError:
        raise SceneError(f"solver = {name!r}: unknown solver (available: "
                         f"{', '.join(available_solvers())})") from None


def register_structure(name: str, cls=None):
    """Register a structure factory (e.g. 'tethered_wall') under ``name``; usable as a decorator."""
    return register(STRUCTURES, name, cls)


def get_structure(name: str):
    """The structure factory registered under ``name`` (group ``ibframe.structures``)."""
    return lookup(STRUCTURES, name)
