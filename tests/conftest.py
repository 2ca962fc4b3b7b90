"""Shared fixtures, and one numba cache per test process.

numba's on-disk cache (``cache=True``) is not safe for two processes that compile different
signatures of one kernel at the same moment: both read the cache index before either writes
it, both pick data file ``.1.nbc``, and the index one leaves can point at the data the other
wrote, so a later load runs code compiled for other types (numba's caching.py,
``IndexDataCacheFile.save``; numba issues 4807, 10128). A fresh clone's suite under xdist is
that case, every worker compiling the kernels at once. (The worker that two CI runs lost in the
ensemble test was not this race but HDF5's, after the SIGKILL test's restart into a killed
writer's file: see ibframe.io.clear_swmr_mark.)

So each xdist worker keeps its own cache, in this checkout's ``.pytest_cache/numba/<worker>``
(git-ignored; a fresh clone's is cold, and no other user's folder is ever read), or under
NUMBA_CACHE_DIR if the user set one; a second run of the suite reuses it. What a worker spawns
inherits the variable: its Dask workers share its folder, which is safe while they compile the
same signatures (they run the same scene), and so do its CLI subprocesses. The base is kept in
IBFRAME_TEST_NUMBA_BASE, so that the xdist controller, which loads this file too, does not
nest the workers' folders under its own.
"""
import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"

_base = os.environ.setdefault("IBFRAME_TEST_NUMBA_BASE", os.environ.get("NUMBA_CACHE_DIR")
                              or str(ROOT / ".pytest_cache" / "numba"))
os.environ["NUMBA_CACHE_DIR"] = os.path.join(_base, os.environ.get("PYTEST_XDIST_WORKER",
                                                                    "main"))
if "numba" in sys.modules:          # imported by a plugin before this file: read the variable again
    sys.modules["numba"].config.reload_config()


@pytest.fixture
def poiseuille_dict():
    """The example Poiseuille scene as a plain dict (fresh copy per test)."""
    from ibframe.scene import read_scene_dict
    return read_scene_dict(EXAMPLES / "poiseuille.toml")


@pytest.fixture
def saved_axes(monkeypatch):
    """A dict whose "axes" is the list of axes of the last figure saved (matplotlib's Agg
    backend; ``Figure.savefig`` wrapped for the test's duration)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.figure
    seen = {}
    orig = matplotlib.figure.Figure.savefig

    def keep(fig, *a, **k):
        seen["axes"] = fig.axes
        return orig(fig, *a, **k)
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", keep)
    return seen
