"""Loading the robot of a robot-specific FMU: the URDF bundled in its resources, else the catalogue's."""

from __future__ import annotations

from fmu_sources.slaves.skin import resource_path
from plant.robots import RobotModel, load_robot


def bundled_robot(name: str, resources: str | None) -> RobotModel:
    """Robot ``name`` from ``resources/robots/<name>.urdf`` when present (inside an FMU)."""
    return load_robot(name, urdf=resource_path(resources, "robots", f"{name}.urdf"))
