import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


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
