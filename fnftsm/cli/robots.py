"""``python -m fnftsm robots``: the robot names load_robot accepts, then those it refuses."""

from __future__ import annotations

__all__ = ["run_robots"]


def run_robots() -> int:
    """Print the fixed-base robot names, one per line, then the refused ones, marked."""
    from fnftsm.dynamics.loading import DEFAULT_LOCKS, robot_catalog

    catalog = robot_catalog()
    for name, kind in catalog.items():
        if kind == "fixed":
            locks = DEFAULT_LOCKS.get(name)
            print(f"{name}  (locks by default: {' '.join(locks[0])})" if locks else name)
    refused = {"floating": "floating base", "sdf": "SDF model"}
    for kind, why in refused.items():
        names = [n for n, k in catalog.items() if k == kind]
        if names:
            print(f"# refused by load_robot ({why}; fnftsm controls fixed-base URDF arms): {' '.join(names)}")
    return 0
