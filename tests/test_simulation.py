"""The model apart from the loop: Model.step/state, Simulation callbacks on their schedules,
stop(), run(duration) against run(until); scenes from Python with SI numbers or pint."""
import math

import numpy as np
import pint
import pytest

import ibframe
from ibframe import AtEnd, IterationInterval, Model, Simulation, TimeInterval, WallTimeInterval
from ibframe.errors import SceneError
from ibframe.registry import available_solvers
from ibframe.scene import Domain, Fluid, Scene, Time, load_scene
from ibframe.stepping import available_schemes
from tests.scenes import make_scene, merged, scene_dict

SOLVERS = available_solvers()


def couette(solver="lbm", **sections):
    """The Couette flow of tests.scenes (8 um by 16 um, h = 1 um, top wall at 3 mm/s, 1.2 cP,
    dt = 1e-7 s, 200 steps), without the end-of-run profile plot."""
    return make_scene("couette", solver, **merged({"output": {"profile_plot": False}},
                                                  **sections))


def test_iteration_and_time_schedules_fire_at_their_steps():
    sim = ibframe.build(couette())          # 200 steps of 1e-7 s
    seen = {"it": [], "time": []}
    sim.add_callback(lambda s: seen["it"].append(s.solver.step_count), IterationInterval(30))
    # 3.04e-6 s is 30.4 steps: the nearest whole number of steps, 30
    sim.add_callback(lambda s: seen["time"].append(s.solver.step_count), TimeInterval(3.04e-6))
    res = sim.run(progress=False, output=False)
    assert res.steps == 200 and res.stopped is None
    assert seen["it"] == list(range(30, 201, 30))
    assert seen["time"] == seen["it"]


def test_wall_time_schedule_fires_between_chunks():
    sim = ibframe.build(couette())
    calls = []
    sim.add_callback(lambda s: calls.append(s.solver.step_count), WallTimeInterval(1e-9))
    sim.run(progress=False, output=False)
    # chunks end at the guard's 50 steps and the frames' 20: every chunk end, each once
    assert calls == sorted(set(calls)) and calls[-1] == 200 and len(calls) >= 10


def test_bad_schedules_are_refused():
    with pytest.raises(ValueError):
        IterationInterval(0)
    with pytest.raises(ValueError):
        TimeInterval(-1.0)
    sim = ibframe.build(couette())
    with pytest.raises(TypeError):
        sim.add_callback(print, 5)


def test_stop_from_a_callback_ends_the_run_and_writes_the_last_frame(tmp_path):
    sim = ibframe.build(couette())
    sim.add_callback(lambda s: s.stop("enough") if s.solver.step_count >= 70 else None,
                     IterationInterval(35))
    res = sim.run(progress=False, directory=tmp_path)
    assert res.stopped == "enough" and res.steps == 70
    import h5py
    with h5py.File(res.h5_path) as f:
        steps = list(f["frames/step"][...])
    assert steps == [0, 20, 40, 60, 70]     # frames every 20 steps, then the one it stopped at


@pytest.mark.parametrize("solver", SOLVERS)
def test_run_in_slices_equals_one_run_bit_for_bit(solver):
    a = ibframe.build(couette(solver))
    a.run(progress=False, output=False)
    b = ibframe.build(couette(solver))
    r1 = b.run(duration=0.8e-5, progress=False, output=False)
    r2 = b.run(duration=1.2e-5, progress=False, output=False)   # 'for this long from now'
    assert (r1.steps, r2.steps) == (80, 120)
    c = ibframe.build(couette(solver))
    c.run(until=0.8e-5, progress=False, output=False)
    c.run(until=2e-5, progress=False, output=False)             # an absolute end time
    c.run(until=2e-5, progress=False, output=False)             # already there: no step
    for other in (b, c):
        assert other.solver.step_count == 200
        np.testing.assert_array_equal(other.solver.fields()["velocity"],
                                      a.solver.fields()["velocity"])


def test_model_state_round_trip_continues_bit_for_bit():
    scene = couette(cells=[{"kind": "platelet", "center": ["4 um", "8 um"],
                            "marker_spacing": 0.5}])
    m = Model(scene)
    m.step(30)
    saved = m.state()
    m.step(20)
    end = m.structures.X.copy()
    m2 = Model(scene)
    m2.load_state(saved)
    assert m2.step_count == 30 and m2.t == pytest.approx(3e-6, rel=1e-12)
    m2.step(20)
    np.testing.assert_array_equal(m2.structures.X, end)
    np.testing.assert_array_equal(m2.solver.fields()["velocity"], m.solver.fields()["velocity"])


def test_simulation_runs_a_model_built_apart():
    m = Model(couette())
    sim = Simulation(m)
    assert sim.model is m and sim.solver is m.solver
    sim.run(progress=False, output=False)
    assert m.step_count == 200


def test_the_scheme_named_seed_is_read_as_explicit():
    s = couette(ib={"scheme": "seed"})
    assert s.ib.scheme == "explicit"
    available = ", ".join(available_schemes())
    with pytest.raises(SceneError, match=rf"ib.scheme = 'crank'.*available: {available}"):
        couette(ib={"scheme": "crank"})


def test_python_callers_pass_pint_quantities_or_si_numbers():
    u = pint.UnitRegistry()                   # any registry: converted through its units
    a = couette()
    b = couette(fluid={"viscosity": 1.2 * u.centipoise},
                domain={"length": 8 * u.micrometer, "width": "16 um", "h": 1e-3 * u.mm})
    assert b == a
    c = load_scene({"name": "c", "domain": {"length": 8e-6, "width": 16e-6, "h": 1e-6},
                    "fluid": {"viscosity": 1.2e-3},
                    "flow": {"drive": "couette", "top_wall_velocity": 3e-3},
                    "time": {"dt": 1e-7, "duration": 2e-5}, "output": {"profile_plot": False}},
                   numbers_in_si=True)
    assert c == a
    with pytest.raises(SceneError, match="domain.length = 8e-06: missing unit"):
        load_scene(scene_dict("couette", domain={"length": 8e-6}))
    with pytest.raises(SceneError, match="wrong unit"):
        couette(fluid={"viscosity": 1.2 * u.meter})
    # the dataclasses built in Python take SI numbers
    d = Scene(domain=Domain(length=8e-6, width=16e-6, h=1e-6), fluid=Fluid(viscosity=1.2e-3),
              time=Time(dt=1e-7, duration=2e-5))
    assert d.domain.width == 16e-6 and math.isclose(d.fluid.density, 1000.0)


def test_at_end_callbacks_run_once_when_the_run_ends_and_draw_the_profile(tmp_path):
    sim = ibframe.build(couette(output={"profile_plot": True}))
    ends = []
    sim.add_callback(lambda s: ends.append(s.solver.step_count), AtEnd())
    res = sim.run(progress=False, directory=tmp_path)
    assert ends == [200]
    assert res.profile_png is not None and res.profile_png.stat().st_size > 0
    sim.run(duration=1e-6, progress=False, directory=tmp_path)      # again, once
    assert ends == [200, 210]
