"""Robot-specific FMUs: the robot bundled in the FMU's resources (else the catalogue's).

A built FMU carries ``resources/robots/<robot>.urdf`` and ``resources/robots/<robot>.json`` (the
robot's entry, :func:`fmu_sources.interface.catalogue.robot_to_dict`: controlled frame, locked joints,
q_home, controller defaults), so an FMU of a robot made from any URDF runs in a process that
never heard of it.
"""

from __future__ import annotations

import functools
import json

from fmu_sources.interface.catalogue import robot_from_dict
from fmu_sources.skins.skin import CoreSkin, resource_path
from plant.robots import RobotModel, load_robot


@functools.cache
def bundled_robot(name: str, resources: str | None) -> RobotModel:
    """Robot ``name`` from ``resources/robots/<name>.json`` and ``.urdf`` when present (inside an
    FMU), else from the catalogue. Read once per FMU copy and folder: its instances share it (the
    cores copy the model before changing it: ArmModel's true model, the controller's nominal one)."""
    described = resource_path(resources, "robots", f"{name}.json")
    entry = robot_from_dict(json.loads(described.read_text())) if described else name
    return load_robot(entry, urdf=resource_path(resources, "robots", f"{name}.urdf"))


class RobotCoreSkin(CoreSkin):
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
