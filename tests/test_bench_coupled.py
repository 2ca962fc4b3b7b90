"""``ibframe bench coupled``: the report's invariants (not its speed: that is the benchmark's)."""
import math

from validation.bench.coupled import IB_PHASES, PHASES, Options, run


def test_bench_coupled_report_is_consistent():
    r = run(Options(steps=2, blocks=1))
    assert r["markers"] == 38780 and r["cells"] == 140 and r["grid"] == [700, 350]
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
    iso = r["isolated_seconds"]
    assert set(IB_PHASES) <= set(iso)
    assert math.isclose(r["isolated_ib_over_fluid_step"],
                        sum(iso[p] for p in IB_PHASES) / iso["fluid"], rel_tol=1e-12)
