"""Module paths and names that moved, importable one more release at their old place with a deprecation warning.

A finder at the end of ``sys.meta_path`` serves each old module of :data:`MOVED` as a module that
holds the public names of its new modules, and warns (:class:`~fnftsm.errors.FnftsmDeprecationWarning`)
at the import; no file stays at the old path. :func:`moved_name` serves the names that left
``fnftsm``'s own namespace (:data:`MOVED_NAMES`) the same way.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
import warnings
from importlib.machinery import ModuleSpec
from types import ModuleType

from fnftsm.errors import FnftsmDeprecationWarning

#: Old module -> the modules its names moved to (they go in the release after 0.1).
MOVED: dict[str, tuple[str, ...]] = {
    "fnftsm.paper_cli": ("fnftsm.cli.table1", "fnftsm.paper.table1"),
    "fnftsm.plotting": ("fnftsm.paper.figures",),
    "fnftsm.replay.cli": ("fnftsm.cli.replay",),
    "fnftsm.report.cli": ("fnftsm.cli.report",),
    "fnftsm.tuning.cli": ("fnftsm.cli.tune", "fnftsm.cli.compare"),
    "fnftsm.tuning.evaluator": ("fnftsm.studies.executor",),
}


#: Names ``import fnftsm`` exposed before its public surface shrank -> the module they live in.
MOVED_NAMES: dict[str, str] = {
    **dict.fromkeys(("ComputedTorque", "SlidingModeController", "boundary_layer_smc"), "fnftsm.control"),
    **dict.fromkeys(("RandomPerturbation", "available_robots"), "fnftsm.dynamics"),
    **dict.fromkeys(
        (
            "FnftsmWarning",
            "NonFiniteError",
            "ParameterError",
            "RobotNotFoundError",
            "ShapeError",
            "SimulationDiverged",
            "SimulationInterrupted",
            "StabilityError",
            "UnsupportedModelError",
            "URDFError",
        ),
        "fnftsm.errors",
    ),
}


def moved_name(package: str, name: str) -> object:
    """``package.name`` for a name of :data:`MOVED_NAMES`, with a deprecation warning; else AttributeError."""
    if package != "fnftsm" or name not in MOVED_NAMES:
        raise AttributeError(f"module {package!r} has no attribute {name!r}")
    home = MOVED_NAMES[name]
    warnings.warn(
        f"fnftsm.{name} moved to {home}.{name}; import it from there (the old name goes in the next release)",
        FnftsmDeprecationWarning,
        stacklevel=3,  # the user's line (through the package's __getattr__)
    )
    return getattr(importlib.import_module(home), name)


class _MovedFinder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Finds and loads the old names of :data:`MOVED`."""

    def find_spec(self, fullname: str, path: object = None, target: object = None) -> ModuleSpec | None:
        return importlib.util.spec_from_loader(fullname, self) if fullname in MOVED else None

    def create_module(self, spec: ModuleSpec) -> None:
        return None  # the default module

    def exec_module(self, module: ModuleType) -> None:
        new = MOVED[module.__name__]
        warnings.warn(
            f"{module.__name__} moved to {' and '.join(new)}; import from there (the old path goes in the next "
            "release)",
            FnftsmDeprecationWarning,
            stacklevel=2,  # the import statement (importlib's own frames are skipped)
        )
        for name in new:
            target = importlib.import_module(name)
            public = getattr(target, "__all__", [k for k in vars(target) if not k.startswith("_")])
            module.__dict__.update({k: getattr(target, k) for k in public})


def install() -> None:
    """Put the finder at the end of ``sys.meta_path`` (once)."""
    if not any(isinstance(f, _MovedFinder) for f in sys.meta_path):
        sys.meta_path.append(_MovedFinder())
