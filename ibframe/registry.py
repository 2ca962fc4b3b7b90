"""The one bridge between the core and concrete solvers/structures.

``ibframe`` never imports ``solvers`` or ``structures`` directly. Fluid solvers are found through
the ``ibframe.solvers`` entry-point group (declared in pyproject.toml) or registered explicitly
with :func:`register_solver` (for tests and plug-ins that are not installed).
"""
from __future__ import annotations

from importlib import metadata

from .errors import SceneError

_SOLVERS: dict[str, object] = {}
_ENTRY_POINTS_LOADED = False


def register_solver(name: str, cls=None):
    """Register a FluidSolver class under ``name``; usable as a decorator."""

    def deco(c):
        _SOLVERS[name] = c
        return c

    return deco(cls) if cls is not None else deco


def _entry_points(group: str = "ibframe.solvers") -> dict[str, metadata.EntryPoint]:
    return {ep.name: ep for ep in metadata.entry_points(group=group)}


def available_solvers() -> list[str]:
    """Names of all solvers known (registered or declared as entry points)."""
    return sorted(set(_SOLVERS) | set(_entry_points()))


def get_solver(name: str):
    """The FluidSolver class registered under ``name`` (loads its entry point on first use)."""
    if name not in _SOLVERS:
        eps = _entry_points()
        if name not in eps:
            raise SceneError(f"solver = {name!r}: unknown solver (available: "
                             f"{', '.join(available_solvers())})")
        _SOLVERS[name] = eps[name].load()
    return _SOLVERS[name]


_STRUCTURES: dict[str, object] = {}


def register_structure(name: str, cls=None):
    """Register a structure class (e.g. 'tethered_wall') under ``name``; usable as a decorator."""

    def deco(c):
        _STRUCTURES[name] = c
        return c

    return deco(cls) if cls is not None else deco


def get_structure(name: str):
    """The structure class registered under ``name`` (entry-point group ``ibframe.structures``)."""
    if name not in _STRUCTURES:
        eps = _entry_points("ibframe.structures")
        if name not in eps:
            raise KeyError(f"unknown structure {name!r} (available: "
                           f"{', '.join(sorted(set(_STRUCTURES) | set(eps)))})")
        _STRUCTURES[name] = eps[name].load()
    return _STRUCTURES[name]


# ---------------------------------------------------------------------------------------------
# Applications: validation cases and benchmarks, looked up by group and name
# ---------------------------------------------------------------------------------------------

from .errors import IbframeError  # noqa: E402

#: entry-point group of the validation cases (``ibframe validate CASE``)
CASES = "ibframe.validation"
#: entry-point group of the benchmarks (``ibframe bench NAME``)
BENCHMARKS = "ibframe.benchmarks"

_ENTRIES: dict[str, dict[str, object]] = {}


class RegistryError(IbframeError, LookupError):
    """No object of that name in the group (message: one line with the names available)."""


def register(group: str, name: str, obj=None):
    """Register ``obj`` under ``name`` in ``group`` (e.g. :data:`CASES`); usable as a decorator.

    An explicit registration takes precedence over an entry point of the same name.

    What the CLI uses of an object in :data:`CASES` or :data:`BENCHMARKS` (built with
    ``validation.base.Case`` / ``Benchmark``): ``name``; ``description`` (one line);
    ``parse(values: dict[str, str]) -> options`` (flag name without dashes, '_' for '-' ->
    the value as typed; raises an IbframeError that names the flag); ``usage() -> list[str]``
    (one line per option); ``run(options) -> dict`` (JSON-ready); and for a case also
    ``summary(result) -> list[str]`` and ``figure(result, png_path) -> list[Path]``.
    """

    def deco(o):
        _ENTRIES.setdefault(group, {})[name] = o
        return o

    return deco(obj) if obj is not None else deco


def unregister(group: str, name: str) -> None:
    """Remove an explicit registration (entry points stay declared)."""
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
