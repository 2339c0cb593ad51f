"""fnftsm: fractional-order sliding mode control of robot manipulators, on Pinocchio.

``import fnftsm`` loads neither matplotlib nor meshcat; plotting and replay functions
import them when called.
"""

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

__version__ = "0.1.0"

__all__ = [
    "FnftsmError",
    "FnftsmWarning",
    "NonFiniteError",
    "ParameterError",
    "Payload",
    "RandomPerturbation",
    "RobotModel",
    "RobotNotFoundError",
    "ShapeError",
    "SimulationDiverged",
    "StabilityError",
    "URDFError",
    "UnsupportedModelError",
    "__version__",
    "available_robots",
    "load_robot",
    "perturb",
]
