"""``ibframe bench coupled``: the report's invariants (not its speed: that is the benchmark's)."""
import math

import pytest

from validation.bench.coupled import IB_PHASES, PHASES, Options, run


@pytest.mark.parametrize("fluid", ["lbm", "fftns"])
def test_bench_coupled_report_is_consistent(fluid):
    """Both solvers (the FFT solver on its default staggered grid: two face grids' stencils)."""
    r = run(Options(fluid=fluid, steps=2, blocks=1))
    walls = 2 * 700 * 2 if fluid == "fftns" else 0       # two tethered walls, markers h/2 apart
    assert r["markers"] == 38780 + walls and r["cells"] == 140 and r["grid"] == [700, 350]
    split = r["split_seconds"]
    assert set(split) == set(PHASES) and all(v > 0 for v in split.values())
    # one block: the step is exactly the sum of its timed phases
    assert math.isclose(r["seconds_per_step"], sum(split.values()), rel_tol=1e-12)
    assert math.isclose(r["ib_seconds"], sum(split[p] for p in IB_PHASES), rel_tol=1e-12)
    assert math.isclose(r["fluid_fraction"], split["fluid"] / r["seconds_per_step"],
                        rel_tol=1e-12)
    assert 0 < r["fluid_fraction"] < 1
    floor = r["floor_seconds"]
    assert set(floor) == {"spread_bare", "interpolate_bare", "clear"}
    assert math.isclose(r["floor_over_fluid_step"],
                        sum(floor.values()) / r["isolated_seconds"]["fluid"], rel_tol=1e-12)
    assert math.isclose(r["ib_over_floor"], r["ib_seconds"] / sum(floor.values()),
                        rel_tol=1e-12)
    full = r["floor_all_seconds"]
    assert set(full) == set(floor) | {"forces_stream", "stencil_stream"}
    assert all(full[key] == floor[key] for key in floor) and full["forces_stream"] > 0
    assert math.isclose(r["ib_over_floor_all"], r["ib_seconds"] / sum(full.values()),
                        rel_tol=1e-12)
    assert r["ib_over_floor_all"] < r["ib_over_floor"]
    # the forces' arithmetic: a set of whole cells (the bench's red cells have 277 markers each)
    # within 4096 markers, and the roofline floor takes the larger of it and the forces' stream
    arith = r["forces_arithmetic"]
    assert arith["markers_in_cache"] == 14 * 277
    assert arith["ns_per_marker_in_cache"] > 0 and arith["ns_per_marker_all"] > 0
    assert math.isclose(arith["seconds"], arith["ns_per_marker_in_cache"] * 1e-9 * 38780
                        / r["threads"], rel_tol=1e-12)
    roof = r["floor_roofline_seconds"]
    assert set(roof) == set(full) - {"forces_stream"} | {"forces"}
    assert roof["forces"] == max(full["forces_stream"], arith["seconds"])
    assert all(roof[key] == full[key] for key in full if key != "forces_stream")
    assert math.isclose(r["ib_over_floor_roofline"], r["ib_seconds"] / sum(roof.values()),
                        rel_tol=1e-12)
    assert r["ib_over_floor_roofline"] <= r["ib_over_floor_all"]
    iso = r["isolated_seconds"]
    assert set(IB_PHASES) <= set(iso)
    assert math.isclose(r["isolated_ib_over_fluid_step"],
                        sum(iso[p] for p in IB_PHASES) / iso["fluid"], rel_tol=1e-12)


def test_bench_coupled_in_float32_uses_float32_grids():
    """--precision float32: the LBM's populations and the IB force / velocity grids are float32
    (the report says which), the step is still the sum of its phases."""
    r = run(Options(steps=2, blocks=1, precision="float32"))
    assert r["precision"] == "float32"
    assert math.isclose(r["seconds_per_step"], sum(r["split_seconds"].values()), rel_tol=1e-12)
    assert run(Options(steps=1, blocks=1))["precision"] == "float64"


def test_whole_blood_bench_gives_each_combination_its_dt_and_rate():
    """bench whole-blood on a coarse grid (40 across, 10 % hematocrit), LBM, both presets: one
    row each; the seed's red cell (K = 5e2 dyn/cm) gets dt / sqrt(500 / 4) of the reduced
    preset's (the explicit-IB estimate c sqrt(rho h^3 / E) with E the area modulus; 1 %), unless
    the LBM's tau cap sets the reduced one; the simulated ms per wall hour is dt / seconds per
    step; guard and frame costs are positive fractions."""
    import math

    from validation.bench import whole_blood as wb
    r = wb.run(wb.Options(solvers=("lbm",), resolutions=(40,), presets=("seed", "reduced"),
                          hematocrit=0.1, steps=2, blocks=1, threads=1))
    seed, red = r["rows"]
    assert (seed["preset"], red["preset"]) == ("seed", "reduced")
    assert seed["red_cells"] == red["red_cells"] > 0 and seed["platelets"] == 12
    if "explicit-IB" in red["dt_rule"]:
        assert red["dt_s"] / seed["dt_s"] == pytest.approx(math.sqrt(500 / 4), rel=0.01)
    for x in r["rows"]:
        assert x["simulated_ms_per_wall_hour"] == pytest.approx(
            x["dt_s"] * 1e3 * 3600 / x["seconds_per_step"], rel=1e-12)
        assert x["guard_fraction"] > 0 and x["frame_fraction"] > 0
        assert x["checkpoint_seconds"] > 0


def test_whole_blood_bench_runs_the_lbm_in_each_precision_asked_and_the_fft_in_float64():
    """--precisions float64,float32 with both solvers (40 across, 10 % hematocrit, reduced):
    three rows, the LBM's in float64 and float32 (the solver's storage dtype, read back), the FFT
    solver's in float64 only; the precision does not change the dt (the same packed scene and
    membrane limit: equal to 1e-12)."""
    from validation.bench import whole_blood as wb
    r = wb.run(wb.Options(solvers=("lbm", "fftns"), resolutions=(40,), presets=("reduced",),
                          precisions=("float64", "float32"), hematocrit=0.1, steps=1,
                          blocks=1, threads=1))
    got = [(x["solver"], x["precision"]) for x in r["rows"]]
    assert got == [("lbm", "float64"), ("lbm", "float32"), ("fftns", "float64")]
    f64, f32 = r["rows"][:2]
    assert f32["dt_s"] == pytest.approx(f64["dt_s"], rel=1e-12)
    assert f32["markers"] == f64["markers"]


def test_whole_blood_bench_runs_the_implicit_scheme_on_both_solvers_at_the_dts_asked():
    """--schemes explicit,implicit with both solvers (40 across, 10 % hematocrit, the seed's
    moduli), --implicit-dts 1e-7,1e-6: the explicit rows on both solvers at the explicit rule,
    then the implicit rows on the LBM (float64) and on the FFT solver (it loads only in Stokes
    mode), at exactly the dts asked, each with its dt over the explicit membrane limit (the
    explicit row's dt is 0.7 of that limit when the limit sets it: 1 %) and at least one GMRES
    iteration and 3 operator applications a step; an implicit scheme with only the LBM in
    float32 is refused before any work."""
    import re

    from validation.base import OptionError
    from validation.bench import whole_blood as wb
    r = wb.run(wb.Options(solvers=("lbm", "fftns"), resolutions=(40,), presets=("seed",),
                          hematocrit=0.1, steps=1, blocks=1, threads=1,
                          schemes=("explicit", "implicit"), implicit_dts=(1e-7, 1e-6)))
    got = [(x["solver"], x["scheme"], x["dt_s"] if x["scheme"] == "implicit" else None)
           for x in r["rows"]]
    assert got == [("lbm", "explicit", None), ("fftns", "explicit", None),
                   ("lbm", "implicit", 1e-7), ("lbm", "implicit", 1e-6),
                   ("fftns", "implicit", 1e-7), ("fftns", "implicit", 1e-6)]
    explicit = {x["solver"]: x for x in r["rows"][:2]}
    for x in r["rows"][2:]:
        ratio = float(re.search(r"([0-9.e+-]+)x the explicit", x["dt_rule"]).group(1))
        e = explicit[x["solver"]]
        if "explicit-IB" in e["dt_rule"]:
            assert ratio == pytest.approx(x["dt_s"] / (e["dt_s"] / 0.7), rel=0.01)
        assert x["gmres_iterations_last_step"] >= 1 and x["applications_per_step"] >= 3
    with pytest.raises(OptionError, match="or float64 to --precisions for the LBM"):
        wb.BENCHMARK.parse({"solvers": "lbm", "precisions": "float32", "schemes": "implicit"})


def test_whole_blood_bench_keeps_a_row_the_solver_refuses_at_its_dt():
    """The LBM at an implicit dt of 1e-5 s on the 40-across grid (lattice Mach number 0.19 for
    the expected speed, above lbm.max_mach = 0.1): the row carries the scene's error and no
    timing, instead of ending the benchmark."""
    from validation.bench import whole_blood as wb
    row = wb.one("lbm", 40, "seed", 0.1, 1, 1, 1, "float64", "implicit", 1e-5)
    assert "lbm.max_mach" in row["error"] and row["seconds_per_step"] is None
    assert row["dt_s"] == 1e-5 and row["steps_done"] == 0
