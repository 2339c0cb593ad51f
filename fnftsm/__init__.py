"""fnftsm: fractional-order sliding mode control of robot manipulators, on Pinocchio.

What a first run needs is here::

    import fnftsm

    robot = fnftsm.load_robot("two_link")  # or "ur5", "panda", a URDF path
    plant = fnftsm.perturb(robot, payload=fnftsm.Payload("tool", 2.0))  # the "true" plant
    ctrl = fnftsm.method1(robot, 1e-3)  # the paper's method 1 at a 1 ms control period
    ref = fnftsm.SinusoidReference([0.0, 0.0], amplitude=0.3, frequency=0.5)
    result = fnftsm.simulate(plant, ctrl, ref, duration=2.0)

Everything else is in its subpackage: :mod:`fnftsm.control` (parts, baselines, the registry),
:mod:`fnftsm.dynamics` (perturbations), :mod:`fnftsm.reference`, :mod:`fnftsm.disturbance`,
:mod:`fnftsm.metrics`, :mod:`fnftsm.errors`, :mod:`fnftsm.paper`, :mod:`fnftsm.studies`,
:mod:`fnftsm.tuning`, :mod:`fnftsm.replay`, :mod:`fnftsm.report`. ``import fnftsm`` loads neither
matplotlib nor meshcat; plotting and replay functions import them when called.
"""

from typing import Any

from fnftsm import _moved
from fnftsm.control import method1, method2, method3
from fnftsm.dynamics import Payload, RobotModel, load_robot, perturb
from fnftsm.errors import FnftsmError
from fnftsm.reference import SinusoidReference
from fnftsm.result import Result
from fnftsm.simulation import simulate

__version__ = "0.1.0"

__all__ = [
    "FnftsmError",
    "Payload",
    "Result",
    "RobotModel",
    "SinusoidReference",
    "__version__",
    "load_robot",
    "method1",
    "method2",
    "method3",
    "perturb",
    "simulate",
]

_moved.install()


def __getattr__(name: str) -> Any:
    """The names that left ``fnftsm``'s namespace, for one more release, with a deprecation warning."""
    return _moved.moved_name(__name__, name)
