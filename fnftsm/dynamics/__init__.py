"""The dynamics layer: the only part of fnftsm that calls Pinocchio."""

from fnftsm.dynamics.loading import (
    BUILTIN_ROBOTS,
    DEFAULT_LOCKS,
    available_robots,
    load_robot,
    rebuild_robot,
    robot_catalog,
    robots_dir,
)
from fnftsm.dynamics.perturbation import Payload, RandomPerturbation, perturb, perturb_from_record
from fnftsm.dynamics.robot import SUPPORTED_JOINTS, RobotModel

__all__ = [
    "BUILTIN_ROBOTS",
    "DEFAULT_LOCKS",
    "SUPPORTED_JOINTS",
    "Payload",
    "RandomPerturbation",
    "RobotModel",
    "available_robots",
    "load_robot",
    "perturb",
    "perturb_from_record",
    "rebuild_robot",
    "robot_catalog",
    "robots_dir",
]
