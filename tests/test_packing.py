"""Random packing of cells to a target hematocrit, and the run's random-number generator: the
same scene and seed give the same cells; the generator's state travels in checkpoints."""
import numpy as np
import pytest

import ibframe
from ibframe.errors import SceneError
from tests.scenes import merged, scene_dict

H = 0.5e-6


def packed(seed=1, hct=0.3, platelets=2, gap=None, attempts=None, **extra):
    """A 40 um by 20 um channel at rest (walls at y = 0 and 20 um), h = 0.5 um, 1.2 cP,
    dt = 1e-8 s, 10 steps, packed at hematocrit ``hct`` with ``platelets`` platelets; built."""
    raw = scene_dict("channel", name="pk", seed=seed,
                     domain={"length": "40 um", "width": "20 um", "h": f"{H!r} m"},
                     time={"dt": "1e-8 s", "duration": "1e-7 s"},
                     packing={"hematocrit": hct, "platelets": platelets, "gap": gap,
                              "max_attempts": attempts})
    return ibframe.build(ibframe.load_scene(merged(raw, **extra)))


def test_packing_reaches_the_hematocrit_without_contacts():
    sim = packed(hct=0.3, platelets=2, gap="0.4 um")
    kinds = [c.kind for c in sim.scene.cells]
    ms = sim.cells
    rbc_area = abs(ms.areas(ms.initial_positions())[kinds.index("rbc")])
    assert kinds.count("rbc") == round(0.3 * 40e-6 * 20e-6 / rbc_area)       # 17 cells
    assert kinds.count("platelet") == 2
    X = sim.structures.X
    assert X[:, 1].min() >= 0.4e-6 and X[:, 1].max() <= 20e-6 - 0.4e-6       # gap to the walls
    # smallest distance between markers of different cells (x periodic) >= gap
    owner = np.repeat(np.arange(len(kinds)), np.diff(ms.offsets))
    dx = X[:, None, 0] - X[None, :, 0]
    dx -= 40e-6 * np.round(dx / 40e-6)
    d = np.hypot(dx, X[:, None, 1] - X[None, :, 1])
    d[owner[:, None] == owner[None, :]] = np.inf
    assert d.min() >= 0.4e-6 * (1 - 1e-12)
    hct = np.sum(np.abs(ms.areas(X))[np.array(kinds) == "rbc"]) / (40e-6 * 20e-6)
    assert hct == pytest.approx(0.3, abs=0.5 * rbc_area / (40e-6 * 20e-6))


def test_packing_marker_spacing_sets_the_placed_cells_markers_and_the_gap():
    """packing.marker_spacing = 1 (markers h apart): every placed cell carries it, each red cell
    has half the markers of the h/2 default (+-1), the red-cell count (from the h/2 outline)
    and, with the structured start, the centres and angles are those of the default (to
    0.02 um and 0.1 degrees: the slots differ by the outlines' nm-small extents), and two
    cells' markers stay at least h apart whatever packing.gap says; the run is warned that
    markers above h/2 may leak."""
    a = packed(hct=0.3, platelets=2, gap="0.25 um", packing={"arrangement": "structured"})
    from ibframe.errors import IbframeWarning
    with pytest.warns(IbframeWarning, match="marker_spacing above h/2"):
        b = packed(hct=0.3, platelets=2, gap="0.25 um",
                   packing={"arrangement": "structured", "marker_spacing": 1.0})
    assert all(c.marker_spacing == 1.0 for c in b.scene.cells)
    assert [c.kind for c in a.scene.cells] == [c.kind for c in b.scene.cells]
    na, nb = np.diff(a.cells.offsets), np.diff(b.cells.offsets)
    rbc = np.array([c.kind == "rbc" for c in a.scene.cells])
    assert np.all(np.abs(na[rbc] - 2 * nb[rbc]) <= 2)
    assert _min_distance_between_cells(b, 40e-6) >= H * (1 - 1e-12)
    c = packed(hct=0.3, platelets=2, gap="0.5 um", packing={"arrangement": "structured"})
    with pytest.warns(IbframeWarning, match="marker_spacing above h/2"):
        d = packed(hct=0.3, platelets=2, gap="0.5 um",
                   packing={"arrangement": "structured", "marker_spacing": 1.0})
    # the same draws: the slots and jitter differ only by the outlines' extents (nm apart)
    np.testing.assert_allclose([x.center for x in c.scene.cells],
                               [x.center for x in d.scene.cells], rtol=0, atol=0.02e-6)
    np.testing.assert_allclose([x.angle_deg for x in c.scene.cells],
                               [x.angle_deg for x in d.scene.cells], rtol=0, atol=0.1)


def test_same_seed_same_cells_other_seed_other_cells():
    a, b, c = packed(seed=4), packed(seed=4), packed(seed=5)
    np.testing.assert_array_equal(a.structures.X, b.structures.X)
    assert a.structures.X.shape != c.structures.X.shape or \
        not np.array_equal(a.structures.X, c.structures.X)


def test_packing_goes_around_hand_placed_cells():
    sim = packed(hct=0.2, platelets=0,
                 cells=[{"kind": "rbc", "center": ["20 um", "10 um"], "angle_deg": 0}])
    assert sim.scene.cells[0].center == pytest.approx((20e-6, 10e-6))  # listed cells come first
    assert len(sim.scene.cells) == 12
    X, n0 = sim.structures.X, sim.cells.offsets[1]
    d = np.hypot(X[:n0, None, 0] - X[None, n0:, 0], X[:n0, None, 1] - X[None, n0:, 1])
    assert d.min() >= H * (1 - 1e-12)                      # the default gap, h


def test_too_dense_packing_is_a_clear_error():
    with pytest.raises(SceneError, match=r"could not be placed in 100 tries \(packing.max_attempts\)"):
        packed(hct=0.58, platelets=0, gap="0.5 um", attempts=100)


def _min_distance_between_cells(sim, Lx):
    X, off = sim.structures.X, sim.cells.offsets
    owner = np.repeat(np.arange(len(off) - 1), np.diff(off))
    dx = X[:, None, 0] - X[None, :, 0]
    dx -= Lx * np.round(dx / Lx)
    d = np.hypot(dx, X[:, None, 1] - X[None, :, 1])
    d[owner[:, None] == owner[None, :]] = np.inf
    return d.min()


LONG = {"length": "50 um"}


def test_structured_packing_reaches_a_hematocrit_the_random_one_jams_at():
    """40 % with 4 platelets in a 50 x 20 um channel, the gap h/2 (the marker spacing): random sequential addition jams (the error), the
    seed's structured start places all of them, every marker pair of two cells >= the gap, every
    marker >= the gap from the walls, and the platelets one per band of the channel (sorted by
    height, platelet k lies in the k-th of 4 equal bands, give or take one slot row)."""
    with pytest.raises(SceneError, match="packing.arrangement = 'structured' packs denser"):
        packed(hct=0.4, platelets=4, gap="0.25 um", attempts=2000, domain=LONG)
    sim = packed(hct=0.4, platelets=4, gap="0.25 um", domain=LONG,
                 packing={"arrangement": "structured"})
    kinds = [c.kind for c in sim.scene.cells]
    ms = sim.cells
    rbc_area = abs(ms.areas(ms.initial_positions())[kinds.index("rbc")])
    assert kinds.count("rbc") == round(0.4 * 50e-6 * 20e-6 / rbc_area)
    assert kinds.count("platelet") == 4
    X = sim.structures.X
    assert X[:, 1].min() >= 0.25e-6 * (1 - 1e-12) and X[:, 1].max() <= 20e-6 - 0.25e-6 * (1 - 1e-12)
    assert _min_distance_between_cells(sim, 50e-6) >= 0.25e-6 * (1 - 1e-12)
    angles = np.array([c.angle_deg for c in sim.scene.cells])
    assert np.abs(angles).max() <= 30.0                      # within the limit
    assert (angles > 1).sum() >= 5 and (angles < -1).sum() >= 5   # turned both ways (tight slots)
    yp = np.sort([c.center[1] for c in sim.scene.cells if c.kind == "platelet"])
    from structures.packing import lattices
    from structures.shapes import rest_shape
    ext = np.ptp(rest_shape("rbc", 0.5 * H, None), axis=0)
    nc, nr = lattices(len(kinds), ext, 0.25e-6, 50e-6, 19.5e-6)[0]
    sy = 19.5e-6 / nr
    for k, y in enumerate(yp):      # platelet k in a row of band k: rows floor(k nr / 4) ..
        lo, hi = (k * nr) // 4, -(-((k + 1) * nr) // 4) - 1     # .. ceil((k + 1) nr / 4) - 1
        assert 0.25e-6 + lo * sy <= y <= 0.25e-6 + (hi + 1) * sy


def test_structured_packing_in_a_periodic_box_keeps_the_gap_across_both_seams():
    """No walls: the lattice fills the whole height; a hand-listed cell across the x and the y
    seam blocks the slots it reaches there; every marker pair of two cells >= the gap with the
    nearest image in x and in y."""
    raw = scene_dict("periodic", name="pp", seed=4,
                     domain={"length": "40 um", "width": "20 um", "h": f"{H!r} m"},
                     time={"dt": "1e-8 s", "duration": "1e-7 s"},
                     cells=[{"kind": "rbc", "center": ["39 um", "19.5 um"], "angle_deg": 20}],
                     packing={"hematocrit": 0.25, "platelets": 2, "gap": "0.5 um",
                              "arrangement": "structured"})
    sim = ibframe.build(ibframe.load_scene(raw))
    assert len(sim.scene.cells) == 1 + round(0.25 * 40e-6 * 20e-6 / 14.227e-12) + 2
    X, off = sim.structures.X, sim.cells.offsets
    owner = np.repeat(np.arange(len(off) - 1), np.diff(off))
    dx = X[:, None, 0] - X[None, :, 0]
    dx -= 40e-6 * np.round(dx / 40e-6)
    dy = X[:, None, 1] - X[None, :, 1]
    dy -= 20e-6 * np.round(dy / 20e-6)
    d = np.hypot(dx, dy)
    d[owner[:, None] == owner[None, :]] = np.inf
    assert d.min() >= 0.5e-6 * (1 - 1e-12)


def test_structured_packing_goes_around_hand_listed_cells_and_keeps_its_seed():
    """A hand-listed cell blocks the slots it sits on: they are swapped for free ones, no packed
    marker comes within the gap of it; the same seed gives the same cells, another seed others."""
    extra = dict(cells=[{"kind": "rbc", "center": ["20 um", "10 um"], "angle_deg": 90}],
                 packing={"arrangement": "structured"})
    a = packed(seed=2, hct=0.25, platelets=2, gap="0.5 um", **extra)
    b = packed(seed=2, hct=0.25, platelets=2, gap="0.5 um", **extra)
    c = packed(seed=3, hct=0.25, platelets=2, gap="0.5 um", **extra)
    np.testing.assert_array_equal(a.structures.X, b.structures.X)
    assert not np.array_equal(a.structures.X, c.structures.X)
    assert len(a.scene.cells) == 1 + round(0.25 * 40e-6 * 20e-6 / 14.227e-12) + 2
    assert _min_distance_between_cells(a, 40e-6) >= 0.5e-6 * (1 - 1e-12)


def test_checkpoint_carries_the_generator_state(tmp_path):
    """A run that drew random numbers before its checkpoint restarts with the generator where it
    was: the draws after the restart equal those of the uninterrupted run."""
    extra = {"checkpoint": {"interval": "5e-8 s"}, "machine": {"threads": 1},
             "output": {"profile_plot": False}}
    a = packed(seed=9, **extra)
    a.rng.random(7)                                      # a stochastic model's draws
    a.run(progress=False, directory=tmp_path / "a")
    after_a = a.rng.random(3)
    b = packed(seed=9, **extra)
    b.rng.random(7)
    b.run(duration=6e-8, progress=False, directory=tmp_path / "b")
    ck = sorted((tmp_path / "b").glob("pk_step*.ckpt.h5"))[-1]
    c = packed(seed=9, **extra)                          # fresh generator: state after packing
    fresh = np.random.default_rng(9)
    assert c.rng.bit_generator.state != fresh.bit_generator.state  # the packing drew from it
    c.run(progress=False, directory=tmp_path / "b", restart=ck)
    np.testing.assert_array_equal(c.rng.random(3), after_a)
    np.testing.assert_array_equal(c.structures.X, a.structures.X)


def test_packing_in_a_periodic_box_keeps_the_gap_across_both_seams():
    sim = packed(seed=2, hct=0.35, platelets=0, gap="0.4 um",
                 domain={"length": "30 um", "width": "30 um", "h": f"{H!r} m",
                         "y_boundary": "periodic"})
    X, owner = sim.structures.X, np.repeat(np.arange(len(sim.scene.cells)),
                                             np.diff(sim.cells.offsets))
    d = [X[:, None, i] - X[None, :, i] for i in range(2)]
    d = [v - 30e-6 * np.round(v / 30e-6) for v in d]          # minimum image in x and y
    r = np.hypot(*d)
    r[owner[:, None] == owner[None, :]] = np.inf
    assert len(sim.scene.cells) == round(0.35 * 900e-12 / abs(sim.cells.areas(X)[0]))
    assert r.min() >= 0.4e-6 * (1 - 1e-12)


@pytest.mark.parametrize("seed", range(4))
def test_packing_respects_hand_listed_cells_as_they_start(seed):
    """Around a hand-listed ellipse and a platelet that starts stretched (initial_axes) and a
    36 um circle (packed cells must not land inside it), and with a gap below the marker
    spacing: build_cells' own overlap and wall checks accept every packing."""
    hand = [{"kind": "ellipse", "center": ["10 um", "10 um"], "axes": ["3 um", "2 um"]},
            {"kind": "platelet", "center": ["30 um", "10 um"], "initial_axes": ["3.5 um", "0.5 um"]}]
    sim = packed(seed=seed, hct=0.0, platelets=25, gap="0.05 um", cells=hand)
    assert len(sim.scene.cells) == 27
    big = packed(seed=seed, hct=0.0, platelets=3,
                 domain={"length": "40 um", "width": "40 um", "h": "1 um"},
                 cells=[{"kind": "platelet", "center": ["20 um", "20 um"], "diameter": "36 um"}])
    X, n0 = big.structures.X, big.cells.offsets[1]
    r = np.hypot(X[n0:, 0] - 20e-6, X[n0:, 1] - 20e-6)
    assert np.all(r > 18e-6)                       # outside the big circle, not inside it


def test_saved_scene_reruns_the_same_cells(tmp_path):
    """The scene written to the output lists the packed cells and no packing: loading it back
    gives the same markers without packing again."""
    import h5py
    import json
    sim = packed(seed=3, hct=0.2, output={"profile_plot": False})
    sim.run(progress=False, directory=tmp_path)
    with h5py.File(tmp_path / "pk.h5") as f:
        raw = json.loads(f.attrs["scene"])
    assert raw["packing"]["hematocrit"] == 0 and len(raw["cells"]) == len(sim.scene.cells)
    again = ibframe.build(ibframe.load_scene(raw))
    np.testing.assert_array_equal(again.cells.initial_positions(), sim.cells.initial_positions())
