"""Robot-specific FMUs: the robot's URDF bundled in the FMU's resources (else the catalogue's)."""

from __future__ import annotations

from fmu_sources.slaves.skin import CoreSlave, resource_path
from plant.robots import RobotModel, load_robot


def bundled_robot(name: str, resources: str | None) -> RobotModel:
    """Robot ``name`` from ``resources/robots/<name>.urdf`` when present (inside an FMU)."""
    return load_robot(name, urdf=resource_path(resources, "robots", f"{name}.urdf"))


class RobotCoreSlave(CoreSlave):
    """A skin over a core built for one robot: ``core_class.declarations(robot)``, ``core_class(robot, params)``."""

    robot_name = ""
    core_class: type = object

    def __init__(self, **kwargs) -> None:
        self._robot = bundled_robot(self.robot_name, kwargs.get("resources"))
        super().__init__(**kwargs)

    def declarations(self):
        return self.core_class.declarations(self._robot)

    def make_core(self, params: dict):
        return self.core_class(self._robot, params)
