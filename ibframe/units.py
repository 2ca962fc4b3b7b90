"""Physical quantities in scene files: "1.2 cP", "50 um", "1100 1/s" -> SI floats.

pint does the parsing and the conversion; this module only adds the dimension check and the
one-line error messages. Strings are parsed by pint's expression tokenizer: nothing in a scene
is ever evaluated as Python.
"""
from __future__ import annotations

import math
import numbers

import pint

ureg = pint.UnitRegistry()

#: name -> (SI unit, an example string for error messages)
DIMENSIONS: dict[str, tuple[str, str]] = {
    "length": ("m", "50 um"),
    "time": ("s", "2e-8 s"),
    "velocity": ("m/s", "1 mm/s"),
    "rate": ("1/s", "1100 1/s"),
    "density": ("kg/m^3", "1 g/cm^3"),
    "dynamic_viscosity": ("Pa*s", "1.2 cP"),
    "pressure_gradient": ("Pa/m", "1e5 Pa/m"),
    "force_density": ("N/m^3", "1e5 N/m^3"),
    "tension": ("N/m", "6e-3 dyn/cm"),
    "bending_modulus": ("N*m", "2e-12 dyn*cm"),
}


class UnitError(ValueError):
    """A value could not be read as a quantity of the expected dimension (message is one line)."""


def parse_quantity(value, dim: str, bare_si: bool = False) -> float:
    """Convert ``value`` (a string such as ``"1.2 cP"``, or a pint quantity) to a float in SI
    units.

    Parameters
    ----------
    value : str, pint.Quantity, or (with ``bare_si``) a number
        Number followed by a unit. Bare numbers are refused for dimensional quantities unless
        ``bare_si``: in a scene file the unit must be written, so a value typed from a paper
        cannot be misread. Quantities of any pint registry are accepted.
    dim : str
        One of :data:`DIMENSIONS`.
    bare_si : read a plain int or float as the magnitude in SI units (Python callers).

    Returns
    -------
    float
        The magnitude in the SI unit of ``DIMENSIONS[dim][0]``.
    """
    si, example = DIMENSIONS[dim]
    pretty = dim.replace("_", " ")
    if isinstance(value, pint.Quantity):
        return _to_si(value, str(value), dim)    # converted in the caller's own registry
    if bare_si and isinstance(value, numbers.Real) and not isinstance(value, bool):
        if not math.isfinite(float(value)):
            raise UnitError(f"'{value}' is not a finite number")
        return float(value)
    if isinstance(value, bool) or not isinstance(value, (str, int, float)):
        raise UnitError(f"expected a {pretty} written as a string with its unit, e.g. '{example}'")
    if isinstance(value, (int, float)):
        raise UnitError(f"missing unit: write the {pretty} with its unit, e.g. '{example}'")
    try:
        q = ureg.Quantity(value.strip())
    except Exception:  # pint raises many types (UndefinedUnitError, DefinitionSyntaxError, ...)
        raise UnitError(f"cannot read '{value}' as a {pretty}; write e.g. '{example}'") from None
    if not isinstance(q, pint.Quantity):
        raise UnitError(f"cannot read '{value}' as a {pretty}; write e.g. '{example}'")
    return _to_si(q, value, dim)


def _to_si(q, value, dim: str) -> float:
    si, example = DIMENSIONS[dim]
    pretty = dim.replace("_", " ")
    if q.dimensionless:
        raise UnitError(f"missing unit: write the {pretty} with its unit, e.g. '{example}'")
    try:
        mag = float(q.to(si).magnitude)
    except pint.DimensionalityError:
        raise UnitError(f"wrong unit: '{value}' is not a {pretty} (expected units like "
                        f"{si}, e.g. '{example}')") from None
    except (TypeError, ValueError):
        raise UnitError(f"'{value}': expected one number with a unit") from None
    if not math.isfinite(mag):
        raise UnitError(f"'{value}' is not a finite number")
    return mag

