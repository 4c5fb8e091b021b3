"""Robot loading: a robot's Pinocchio model (:class:`RobotModel`) from its data (:class:`RobotSpec`).

The robots themselves (the project's cartesian3 URDF, the Panda of example-robot-data) are entries
of :mod:`fmu_sources.catalogue`, where :class:`RobotSpec` is defined (a pure-data module, so the
catalogue imports nothing of ``plant``); this module reads only the entries' ``spec`` and knows
nothing of the controller defaults beside it.

example-robot-data (>= 6) ships its URDFs under ``cmeel.prefix/share/example-robot-data/robots``
of the installed distribution but no Python loader, so the file is located from the package
metadata. A built FMU carries its robot's URDF in its resources and passes that path instead.
"""

from __future__ import annotations

import importlib.metadata
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from fmu_sources import catalogue
from fmu_sources.catalogue import RobotSpec

HERE = Path(__file__).parent


def robot_spec(name: str) -> RobotSpec:
    """The data of robot ``name``: the ``spec`` of its catalogue entry; ValueError naming the known robots."""
    return catalogue.robot(name).spec


def urdf_path(name: str) -> Path:
    """Where the URDF of robot ``name`` lies in this Python environment."""
    spec = robot_spec(name)
    if not spec.from_example_robot_data:
        return HERE / "urdf" / spec.urdf
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        raise ValueError(f"robot {name!r} needs the Python package example-robot-data; it is not installed") from None
    path = Path(dist.locate_file(f"cmeel.prefix/share/example-robot-data/robots/{spec.urdf}"))
    if not path.is_file():
        raise ValueError(f"example-robot-data has no {spec.urdf} (looked at {path})")
    return path


@dataclass
class RobotModel:
    """A Pinocchio model of one robot with its controlled point and its joints' units."""

    spec: RobotSpec
    model: pin.Model
    end_effector_id: int

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def nq(self) -> int:
        return self.model.nq

    @property
    def joint_names(self) -> list[str]:
        return [self.model.names[i] for i in range(1, self.model.njoints)]

    @property
    def prismatic(self) -> list[bool]:
        prismatic = ("JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismatic")  # not JointModelPlanar
        return [j.shortname().startswith(prismatic) for j in self.model.joints[1:]]

    @property
    def position_units(self) -> list[str]:
        return ["m" if p else "rad" for p in self.prismatic]

    @property
    def velocity_units(self) -> list[str]:
        return ["m/s" if p else "rad/s" for p in self.prismatic]

    @property
    def effort_units(self) -> list[str]:
        return ["N" if p else "N.m" for p in self.prismatic]

    @property
    def q_home(self) -> np.ndarray:
        return np.array(self.spec.q_home, dtype=float)

    def end_effector_position(self, q) -> np.ndarray:
        """p = forward kinematics of the controlled point at joint positions q."""
        data = self.model.createData()
        pin.framesForwardKinematics(self.model, data, np.asarray(q, dtype=float))
        return data.oMf[self.end_effector_id].translation.copy()


def load_robot(name: str, urdf: str | Path | None = None, payload_mass: float = 0.0) -> RobotModel:
    """Build robot ``name`` (from ``urdf`` when given), locked joints removed, with a payload.

    The payload is a point mass at the end-effector frame, added to the inertia of the body
    that carries it.
    """
    spec = robot_spec(name)
    path = Path(urdf) if urdf is not None else urdf_path(name)
    if not path.is_file():
        raise ValueError(f"URDF of robot {name!r} not found at {path}")
    model = pin.buildModelFromUrdf(str(path))
    if spec.locked_joints:
        locked = [model.getJointId(j) for j in spec.locked_joints]
        model = pin.buildReducedModel(model, locked, pin.neutral(model))
    if not model.existFrame(spec.end_effector):
        raise ValueError(f"robot {name!r} has no frame {spec.end_effector!r}")
    ee = model.getFrameId(spec.end_effector)
    if len(spec.q_home) != model.nq:
        raise ValueError(f"robot {name!r}: q_home has {len(spec.q_home)} entries for {model.nq} joints")
    add_payload(model, ee, payload_mass)
    return RobotModel(spec=spec, model=model, end_effector_id=ee)


def add_payload(model: pin.Model, frame_id: int, mass: float) -> None:
    """Add a point mass ``mass`` (kg) at frame ``frame_id`` to the inertia of its parent joint."""
    if not (mass >= 0.0 and np.isfinite(mass)):
        raise ValueError(f"payload_mass must be a finite number >= 0, got {mass!r}")
    if mass == 0.0:
        return
    frame = model.frames[frame_id]
    point = pin.Inertia(mass, np.zeros(3), np.zeros((3, 3)))
    model.inertias[frame.parentJoint] = model.inertias[frame.parentJoint] + frame.placement.act(point)
