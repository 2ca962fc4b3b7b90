"""The one scene factory of the test suite: a few physical set-ups (kinds), each written once,
that a test changes only where the test is about something else.

    raw = scene_dict("couette", "fftns", time={"duration": "1e-4 s"})   # the plain dict
    scene = make_scene("periodic", flow={"body_force": ["0 N/m^3", "0 N/m^3"]})   # a Scene

The keyword sections are merged key by key over the kind's defaults (:func:`merged`): a value
``None`` removes that key (the scene's default applies), a section ``None`` removes the section,
and anything that is not a dict (``name``, ``seed``, ``cells``, ``solver``) replaces the value.
Every kind is a fluid of viscosity 1.2 cP (nu = 1.2e-6 m^2/s at 1000 kg/m^3) on a grid of
h = 1 um with dt = 1e-7 s, so that the LBM's tau = 1/2 + 3 nu dt / h^2 = 0.86.
"""
import ibframe


def channel() -> dict:
    """A closed channel at rest: 8 um (x, periodic) by 16 um (y, walls at y = 0 and 16 um),
    h = 1 um (8 x 16 nodes), viscosity 1.2 cP, density the scene's default 1000 kg/m^3,
    dt = 1e-7 s (LBM tau = 0.86), 2e-5 s = 200 steps (0.09 of the viscous time W^2 / nu =
    2.1e-4 s). No drive: a test gives the flow it is about."""
    return {"name": "channel",
            "domain": {"length": "8 um", "width": "16 um", "h": "1 um"},
            "fluid": {"viscosity": "1.2 cP"},
            "time": {"dt": "1e-7 s", "duration": "2e-5 s"}}


def couette() -> dict:
    """Couette flow starting from rest: the :func:`channel` (8 um by 16 um, h = 1 um, 1.2 cP,
    1000 kg/m^3, dt = 1e-7 s, 200 steps) with its top wall moving at 3 mm/s and its bottom wall
    at rest (a steady shear rate of 187.5 1/s)."""
    return merged(channel(), name="c",
                  flow={"drive": "couette", "top_wall_velocity": "3 mm/s"})


def periodic() -> dict:
    """A periodic box under a uniform body force, the set-up where velocity = F t / rho exactly:
    16 um by 12 um, periodic in x and y, h = 1 um (16 x 12 nodes), viscosity 1.2 cP, density
    1 g/cm^3, dt = 1e-7 s (LBM tau = 0.86), 2e-5 s = 200 steps, body force
    (2e4, -1e4) N/m^3."""
    return {"name": "box",
            "domain": {"length": "16 um", "width": "12 um", "h": "1 um",
                       "y_boundary": "periodic"},
            "fluid": {"viscosity": "1.2 cP", "density": "1 g/cm^3"},
            "flow": {"drive": "body_force", "body_force": ["2e4 N/m^3", "-1e4 N/m^3"]},
            "time": {"dt": "1e-7 s", "duration": "2e-5 s"}}


#: kind name -> function returning that kind's default scene dict (docstring: its set-up)
KINDS = {"channel": channel, "couette": couette, "periodic": periodic}


def merged(raw: dict, **sections) -> dict:
    """``raw`` with ``sections`` merged in: a dict value is merged key by key into the section of
    that name (a key set to ``None`` is removed); ``None`` removes the section or key; any other
    value replaces what was there. ``raw`` is not changed (its sections are copied)."""
    out = {k: dict(v) if isinstance(v, dict) else v for k, v in raw.items()}
    for key, value in sections.items():
        if value is None:
            out.pop(key, None)
        elif isinstance(value, dict):
            section = dict(out.get(key) or {})
            section.update(value)
            out[key] = {k: v for k, v in section.items() if v is not None}
        else:
            out[key] = value
    return out


def scene_dict(kind: str = "channel", solver: str = "lbm", *, cells=(), **sections) -> dict:
    """The plain scene dict of ``kind`` (one of :data:`KINDS`) for ``solver``, with ``cells``
    (a list of cell tables, as in a scene file) and ``sections`` merged over the kind's
    defaults (see :func:`merged`)."""
    try:
        raw = KINDS[kind]()
    except KeyError:
        raise ValueError(f"scene kind {kind!r}: one of {', '.join(KINDS)}") from None
    raw["solver"] = solver
    if cells:
        raw["cells"] = list(cells)
    return merged(raw, **sections)


def make_scene(kind: str = "channel", solver: str = "lbm", *, cells=(), **sections):
    """``ibframe.load_scene(scene_dict(kind, solver, cells=cells, **sections))``."""
    return ibframe.load_scene(scene_dict(kind, solver, cells=cells, **sections))


def write_toml(path, d: dict):
    """Write the scene dict ``d`` as a TOML file at ``path`` (returned): top-level values, then
    one table per dict section, then an array of tables per list of dicts (``[[cells]]``);
    strings, booleans, numbers and lists of them only."""
    import json

    def val(v):
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(val(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{" + ", ".join(f"{k} = {val(x)}" for k, x in v.items()) + "}"
        return repr(v)

    def tables(v):
        return isinstance(v, list) and v and all(isinstance(x, dict) for x in v)

    lines = [f"{k} = {val(v)}" for k, v in d.items()
             if not isinstance(v, dict) and not tables(v)]
    for k, v in d.items():
        if isinstance(v, dict):
            lines.append(f"[{k}]")
            lines += [f"{kk} = {val(vv)}" for kk, vv in v.items()]
    for k, v in d.items():
        if tables(v):
            for item in v:
                lines.append(f"[[{k}]]")
                lines += [f"{kk} = {val(vv)}" for kk, vv in item.items()]
    path.write_text("\n".join(lines) + "\n")
    return path
