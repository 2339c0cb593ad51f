"""Task space: tool paths in Cartesian space, IK into a joint reference, tool errors in millimetres.

- :mod:`fnftsm.task.paths`: time-parametrised tool pose paths (lines, circles and arcs, Lissajous
  figures, samples from a file);
- :mod:`fnftsm.task.ik`: differential IK with pink on the nominal model into a joint reference;
- :mod:`fnftsm.task.reference`: the splined joint reference (q, v, a consistent, C4);
- :mod:`fnftsm.task.metrics`: tool position and orientation errors of a run, through forward kinematics.

pink is imported when the IK runs, not by ``import fnftsm``.
"""

from fnftsm.task.ik import IKOptions, clear_cache, solve_path, task_home
from fnftsm.task.paths import CirclePath, LinePath, LissajousPath, Path, SampledPath, ToolPose, path_from_dict
from fnftsm.task.reference import SplineReference, TaskReference

__all__ = [
    "CirclePath",
    "IKOptions",
    "LinePath",
    "LissajousPath",
    "Path",
    "SampledPath",
    "SplineReference",
    "TaskReference",
    "ToolPose",
    "clear_cache",
    "path_from_dict",
    "solve_path",
    "task_home",
]
