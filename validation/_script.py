"""Command line shared by the validation scripts: ``--out`` (created) and ``--resolutions``, and
the cases' options checked before any work (:func:`options_of`), so a bad value is one line
``error: ...`` with exit code 2, as from ``ibframe validate``."""
import argparse
import sys
from pathlib import Path


def _resolutions(text: str) -> tuple:
    """``--resolutions``: the rule of the cases' option (whole numbers >= 4, each once, at least
    two for an observed order), as an argparse type."""
    from pydantic import TypeAdapter, ValidationError

    from validation.base import Integers
    try:
        return TypeAdapter(Integers(ge=4, at_least=2, purpose="resolutions for an observed "
                                    "order")).validate_python(text)
    except ValidationError as exc:
        raise argparse.ArgumentTypeError(exc.errors(include_url=False)[0]["msg"]) from None


def parse(resolutions: "str | None" = "16,32,64", more=None):
    """(args, output folder, resolutions tuple or None); ``more(parser)`` adds script options.
    The folder is not created here: a script creates it once its runs' options are checked
    (:func:`options_of`), so a refused value writes nothing."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="results/validation")
    if resolutions:
        ap.add_argument("--resolutions", default=resolutions, type=_resolutions)
    if more:
        more(ap)
    a = ap.parse_args()
    res = tuple(a.resolutions) if resolutions else None
    return a, Path(a.out), res


def options_of(module, **values):
    """``module.Options(**values)``, checked as ``ibframe validate`` checks them (the field
    types, then the case's ``check``: e.g. a grid the solver cannot plan); a refused value
    prints ``error: <case>: <message>`` and exits with code 2, before any work."""
    from ibframe.errors import IbframeError

    case = module.CASE
    try:
        return case.parse(values)
    except IbframeError as exc:
        print(f"error: {case.name}: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
