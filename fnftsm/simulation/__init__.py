"""Closed-loop simulation: :func:`simulate` runs a controller on a plant and returns a :class:`~fnftsm.Result`.

- :mod:`~fnftsm.simulation.simulator`: :func:`simulate`, the one public entry (validates, then runs a mode);
- :mod:`~fnftsm.simulation.sampled`: sampled data (zero-order hold at the control period, RK4 plant);
- :mod:`~fnftsm.simulation.continuous`: continuous time (controller states integrated with the plant);
- :mod:`~fnftsm.simulation.run`: what both modes share (the validated run, its metadata);
- :mod:`~fnftsm.simulation.checks`: the run's numbers and memory, checked before anything is allocated;
- :mod:`~fnftsm.simulation.diagnosis`: the divergence bounds and the likely cause of a divergence.
"""

from fnftsm.simulation.diagnosis import MAX_COORDINATE, MAX_SPEED
from fnftsm.simulation.simulator import simulate

__all__ = ["MAX_COORDINATE", "MAX_SPEED", "simulate"]
