"""Scene loading: units, round trip, and one-line errors for every kind of bad input."""
import copy
import subprocess
import sys

import pytest

import ibframe
from ibframe.scene import load_scene, scene_from_dict, scene_to_dict
from tests.conftest import EXAMPLES


def test_units_are_converted_to_si(poiseuille_dict):
    s = load_scene(poiseuille_dict)
    assert s.fluid.viscosity == pytest.approx(1.2e-3, rel=1e-12)      # 1.2 cP = 1.2 mPa s
    assert s.fluid.density == pytest.approx(1000.0, rel=1e-12)        # 1 g/cm^3
    assert s.domain.width == pytest.approx(50e-6, rel=1e-12)
    assert s.flow.wall_shear_rate == pytest.approx(1100.0, rel=1e-12)
    assert s.time.dt == pytest.approx(1.4e-7, rel=1e-12)


def test_round_trip(poiseuille_dict):
    s = load_scene(poiseuille_dict)
    assert scene_from_dict(scene_to_dict(s)) == s


def test_overrides_and_solver(poiseuille_dict):
    s = load_scene(poiseuille_dict, overrides=["time.dt='7e-8 s'", "lbm.collision=bgk"],
                   solver="lbm")
    assert s.time.dt == pytest.approx(7e-8, rel=1e-12)
    assert s.solver_options.collision == "bgk" and s.options_for("lbm") is s.solver_options


def _with(d, section, key, value):
    d = copy.deepcopy(d)
    if section is None:
        d[key] = value
    elif value is None:
        del d[section][key]
    else:
        d.setdefault(section, {})[key] = value
    return d


BAD = [
    # (section, key, value, words that must appear in the one-line message)
    ("domain", "widht", "50 um", ["domain.widht", "unknown key"]),
    (None, "colour", "red", ["colour", "unknown key"]),
    ("domain", "width", 50, ["domain.width", "missing unit"]),
    ("domain", "width", "50", ["domain.width", "missing unit"]),
    ("domain", "width", "5 s", ["domain.width", "not a length"]),
    ("domain", "h", "1 um/s", ["domain.h", "not a length"]),
    ("domain", "width", "50 furlongz", ["domain.width", "cannot read"]),
    ("fluid", "viscosity", "-1.2 cP", ["fluid.viscosity", "must be > 0"]),
    ("fluid", "viscosity", "0 cP", ["fluid.viscosity", "must be > 0"]),
    ("domain", "h", "0 um", ["domain.h", "must be > 0"]),
    ("domain", "h", "-1 um", ["domain.h", "must be > 0"]),
    ("time", "dt", "0 s", ["time.dt", "must be > 0"]),
    ("time", "dt", "-2e-8 s", ["time.dt", "must be > 0"]),
    ("domain", "h", "0.3 um", ["domain.", "whole number"]),
    ("domain", "length", "20.5 um", ["domain.length", "whole number"]),
    ("lbm", "collision", "mrt", ["lbm.collision", "'bgk' or 'trt'"]),
    ("lbm", "max_mach", 0.5, ["lbm.max_mach", "<= 0.3"]),
    ("flow", "pressure_drop", "1e5 Pa/m", ["flow.pressure_drop", "not used"]),
    ("fluid", "viscosity", None, ["fluid.viscosity", "missing"]),
]


@pytest.mark.parametrize("section,key,value,words", BAD)
def test_bad_value_raises_one_line_scene_error(poiseuille_dict, section, key, value, words):
    d = _with(poiseuille_dict, section, key, value)
    with pytest.raises(ibframe.SceneError) as ei:
        load_scene(d)
    msg = str(ei.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg, msg


def test_tau_not_above_half_is_refused(poiseuille_dict):
    d = _with(poiseuille_dict, "time", "dt", "1e-40 s")
    scene = load_scene(d)  # valid values; only the conversion to lattice units fails
    with pytest.raises(ibframe.SceneError) as ei:
        ibframe.build(scene)
    assert "time.dt" in str(ei.value) and "tau" in str(ei.value) and "> 1/2" in str(ei.value)


def test_mach_above_bound_is_refused(poiseuille_dict):
    # u_max = 1100 * 50e-6 / 4 = 0.01375 m/s; dt = 1e-5 s, h = 1 um: Ma = 0.1375 * sqrt(3) = 0.24
    d = _with(poiseuille_dict, "time", "dt", "1e-5 s")
    with pytest.raises(ibframe.SceneError) as ei:
        ibframe.build(load_scene(d))
    msg = str(ei.value)
    assert "Mach" in msg and "lbm.max_mach = 0.1" in msg and "0.238" in msg


def test_syntax_error_and_non_utf8(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("[domain\nwidth = '50 um'\n")
    with pytest.raises(ibframe.SceneError, match="TOML syntax error"):
        load_scene(p)
    p.write_bytes(b"name = '\xff\xfe'\n")
    with pytest.raises(ibframe.SceneError, match="not UTF-8"):
        load_scene(p)


def test_unit_strings_are_never_evaluated(poiseuille_dict):
    d = _with(poiseuille_dict, "domain", "width", "__import__('os').system('echo hacked') um")
    with pytest.raises(ibframe.SceneError, match="domain.width"):
        load_scene(d)


@pytest.mark.parametrize("override,words", [
    ("domain.width='5 s'", ["domain.width", "not a length"]),
    ("time.dt='1e-40 s'", ["time.dt", "tau"]),
    ("domain.widht='5 um'", ["domain.widht", "unknown key"]),
])
def test_cli_bad_input_exit_2_one_line_nothing_written(tmp_path, override, words):
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "ibframe.cli", "run", str(EXAMPLES / "poiseuille.toml"),
                        "--set", override, "--output", str(out), "--no-progress"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), r.stderr
    assert "Traceback" not in r.stderr
    for w in words:
        assert w in lines[0]
    assert not out.exists()


@pytest.mark.parametrize("name", sorted(p.name for p in EXAMPLES.glob("*.toml")))
def test_example_scenes_validate(name):
    """Every shipped example is a valid scene (the whole-blood one at the seed's lattice)."""
    from ibframe.scene import grid_shape
    sc = load_scene(EXAMPLES / name)
    if name == "whole_blood_40.toml":
        assert grid_shape(sc.domain) == (700, 350) and sc.packing.hematocrit == 0.4


@pytest.mark.parametrize("hct,preset", [(20, "quick"), (40, "quick"), (20, "fine"), (40, "fine")])
def test_quick_whole_blood_scenes_pack_and_run_below_the_membrane_limit(hct, preset):
    """The quick presets pack their hematocrit at h = 0.5 um (the structured start: the random
    one jams there at 40 %), the fine ones at 0.25 um (the 40 % one with the walls' repulsion on,
    the 20 % one in float32), and their dt is 0.67 of the reduced red cell's explicit-IB limit (to 1 %), below the 0.7 the
    validation cases use, as their comment says."""
    import warnings

    from ibframe.errors import IbframeWarning
    from ibframe.simulation import build
    sc = load_scene(EXAMPLES / f"whole_blood_{hct}_{preset}.toml")
    assert sc.domain.h == pytest.approx(0.5e-6 if preset == "quick" else 0.25e-6)
    assert sc.ib.wall_repulsion_range == (0.5e-6 if (hct, preset) == (40, "fine") else 0.0)
    assert sc.solver_options.precision == ("float32" if (hct, preset) == (20, "fine")
                                           else "float64")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IbframeWarning)
        sim = build(sc)
    kinds = [c.kind for c in sim.scene.cells]
    ms = sim.cells
    area = abs(ms.areas(ms.initial_positions())[kinds.index("rbc")])
    assert kinds.count("rbc") == round(hct / 100 * 100e-6 * 50e-6 / area)
    assert kinds.count("platelet") == 12
    assert {c.preset for c in sim.scene.cells if c.kind == "rbc"} == {"reduced"}
    assert sc.time.dt == pytest.approx(0.673 * sim.membrane_dt_limit()[0], rel=0.01)


def test_scene_overrides_reach_every_scene_loaded_and_skip_other_solvers_tables():
    """``ibframe validate CASE --set ...``: within scene_overrides every load_scene applies the
    settings after the scene's own; a setting of another solver's table is skipped by that
    scene (an LBM scene ignores fftns.grid); outside the block nothing is applied (the
    default grid is 'mac')."""
    from ibframe.scene import load_scene, scene_overrides
    from tests.scenes import scene_dict
    with scene_overrides(["fftns.grid=collocated", 'time.dt="2e-7 s"']):
        fft = load_scene(scene_dict("periodic", "fftns"))
        lbm = load_scene(scene_dict("periodic", "lbm"))
        again = load_scene(fft)
    assert load_scene(scene_dict("periodic", "fftns")).solver_options.grid == "mac"
    assert fft.solver_options.grid == "collocated" and again.solver_options.grid == "collocated"
    assert fft.time.dt == pytest.approx(2e-7) and lbm.time.dt == pytest.approx(2e-7)
    assert lbm.solver == "lbm"
    assert load_scene(scene_dict("periodic", "fftns", time={"dt": "1e-7 s"})).time.dt == \
        pytest.approx(1e-7)
    with pytest.raises(ibframe.SceneError, match="must be SECTION.KEY=VALUE"):
        with scene_overrides(["grid=mac"]):
            pass
