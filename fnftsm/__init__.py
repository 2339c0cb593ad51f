"""fnftsm: fractional-order sliding mode control of robot manipulators, on Pinocchio.

``import fnftsm`` loads neither matplotlib nor meshcat; plotting and replay functions
import them when called.
"""

from fnftsm import _moved
from fnftsm.control import ComputedTorque, SlidingModeController, boundary_layer_smc, method1, method2, method3
from fnftsm.dynamics import Payload, RandomPerturbation, RobotModel, available_robots, load_robot, perturb
from fnftsm.errors import (
    FnftsmError,
    FnftsmWarning,
    NonFiniteError,
    ParameterError,
    RobotNotFoundError,
    ShapeError,
    SimulationDiverged,
    StabilityError,
    UnsupportedModelError,
    URDFError,
)
from fnftsm.result import Result
from fnftsm.simulation import simulate

_moved.install()

__version__ = "0.1.0"

__all__ = [
    "ComputedTorque",
    "FnftsmError",
    "FnftsmWarning",
    "NonFiniteError",
    "ParameterError",
    "Payload",
    "RandomPerturbation",
    "Result",
    "RobotModel",
    "RobotNotFoundError",
    "ShapeError",
    "SimulationDiverged",
    "SlidingModeController",
    "StabilityError",
    "URDFError",
    "UnsupportedModelError",
    "__version__",
    "available_robots",
    "boundary_layer_smc",
    "load_robot",
    "method1",
    "method2",
    "method3",
    "perturb",
    "simulate",
]
