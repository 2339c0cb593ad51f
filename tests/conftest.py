"""Shared fixtures: robots are loaded once per session (loading a URDF takes 0.1-1 s)."""

from __future__ import annotations

import signal

import numpy as np
import pytest

import fnftsm

# Tests send SIGINT to fnftsm, in this process and in children. Started as a background job of a
# non-interactive shell, pytest inherits SIGINT ignored (POSIX), and so would every child it starts:
# Python, and fnftsm with it, leaves an ignored SIGINT ignored (as under nohup). Eight signal tests failed
# that way on a fresh clone. The tests are about fnftsm's own handling, so they start from Python's.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture(scope="session")
def two_link() -> fnftsm.RobotModel:
    """The paper's arm (g = 9.8 m/s^2)."""
    return fnftsm.load_robot("two_link")


@pytest.fixture(scope="session")
def ur5() -> fnftsm.RobotModel:
    """example-robot-data's UR5."""
    return fnftsm.load_robot("ur5")


@pytest.fixture(scope="session")
def panda() -> fnftsm.RobotModel:
    """example-robot-data's Panda with both finger joints locked."""
    return fnftsm.load_robot("panda", lock=["panda_finger_joint1", "panda_finger_joint2"])


@pytest.fixture(scope="session")
def kinova() -> fnftsm.RobotModel:
    """example-robot-data's Kinova Jaco (three continuous joints: nq = 9, nv = 6)."""
    return fnftsm.load_robot("kinova")


@pytest.fixture
def rng() -> np.random.Generator:
    """A seeded generator: every random test is reproducible."""
    return np.random.default_rng(42)
