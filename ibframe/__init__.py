"""ibframe: 2D immersed-boundary simulation of blood with pluggable fluid solvers.

Quick start::

    import ibframe
    scene = ibframe.load_scene("examples/poiseuille.toml")
    sim = ibframe.build(scene)          # a Simulation running a Model
    result = sim.run()

The method follows Crowl & Fogelson 2010, "Computational model of whole blood exhibiting lateral
platelet motion induced by red blood cells" (Int. J. Numer. Meth. Biomed. Engng.).
"""
from .errors import IbframeError, SceneError, SimulationError
from .scene import Scene, load_scene
from .model import Model
from .simulation import (AtEnd, IterationInterval, Simulation, TimeInterval, WallTimeInterval,
                         build)

__version__ = "0.1.0"

__all__ = ["IbframeError", "SceneError", "SimulationError", "Scene", "load_scene", "Model",
           "Simulation", "IterationInterval", "TimeInterval", "WallTimeInterval", "AtEnd", "build",
           "__version__"]
