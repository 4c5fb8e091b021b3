"""Robot loading: a robot's Pinocchio model (:class:`RobotModel`) from its data (:class:`RobotSpec`).

The robots themselves (the project's cartesian3 URDF, the Panda of example-robot-data) are entries
of :mod:`fmu_sources.interface.catalogue`, where :class:`RobotSpec` is defined (a pure-data module, so the
catalogue imports nothing of ``plant``); this module reads only the entries' ``spec`` and knows
nothing of the controller defaults beside it.

example-robot-data (>= 6) ships its URDFs under ``cmeel.prefix/share/example-robot-data/robots``
of the installed distribution but no Python loader, so the file is located from the package
metadata. A built FMU carries its robot's URDF in its resources and passes that path instead.

Any serial arm (:func:`robot_from_urdf`, :func:`check_serial`): the controlled frame's chain of
joints from the root is the arm. Joints off that chain are locked at their neutral position
(``pin.buildReducedModel``), which is allowed only for those carried by the chain's last link (a
gripper's fingers, or joints past the controlled frame); a moving joint branching off an earlier
link makes the tree non-serial, a ValueError naming that link. Fixed joints merge into their
parent body (Pinocchio's URDF parser). A ``continuous`` joint is read as ``revolute`` with its
URDF limits (-2 pi, 2 pi when it has none), so every joint has one position (nq = nv). Only the
dynamics are read: no geometry, no meshes.
"""

from __future__ import annotations

import importlib.metadata
import math
import re
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pinocchio as pin

from fmu_sources.interface import catalogue
from fmu_sources.interface.catalogue import Robot, RobotSpec
from plant import posture

HERE = Path(__file__).parent


def robot_spec(name: str) -> RobotSpec:
    """The data of robot ``name``: the ``spec`` of its catalogue entry; ValueError naming the known robots."""
    return catalogue.robot(name).spec


def _entry(robot: str | Robot) -> Robot:
    return robot if isinstance(robot, Robot) else catalogue.robot(robot)


def urdf_path(robot: str | Robot) -> Path:
    """Where the URDF of ``robot`` (a catalogue name or an entry) lies in this Python environment."""
    spec = _entry(robot).spec
    name = spec.name
    if Path(spec.urdf).is_absolute():
        return Path(spec.urdf)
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
    #: the catalogue entry (or run-time entry) the model was built from, carried for the controller's defaults
    entry: Robot | None = None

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


def read_urdf(path: str | Path) -> tuple[pin.Model, dict[str, str]]:
    """The Pinocchio model of the URDF at ``path`` (dynamics only) and {joint: its parent link};
    ``continuous`` joints read as ``revolute`` (module docstring). ValueError naming the file when
    it is missing or does not parse."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"URDF {path} not found")
    try:
        root = ElementTree.parse(path).getroot()
        parents = {j.get("name"): j.find("parent").get("link") for j in root.findall("joint")}
        continuous = [j for j in root.findall("joint") if j.get("type") == "continuous"]
        if not continuous:
            return pin.buildModelFromUrdf(str(path)), parents
        for joint in continuous:
            joint.set("type", "revolute")
            limit = joint.find("limit")
            if limit is None:
                limit = ElementTree.SubElement(joint, "limit", effort="0", velocity="0")
            limit.set("lower", limit.get("lower", repr(-2 * math.pi)))
            limit.set("upper", limit.get("upper", repr(2 * math.pi)))
        return pin.buildModelFromXML(ElementTree.tostring(root, encoding="unicode")), parents
    except (ElementTree.ParseError, AttributeError, RuntimeError, ValueError) as err:
        message = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise ValueError(f"URDF {path} does not parse: {message}") from None


def frame_id(model: pin.Model, frame: str, where: str) -> int:
    """The id of frame ``frame`` (a link's body frame first, when a joint of that name has one too);
    ValueError naming ``where``, the frame and the model's links when there is none."""
    ids = [i for i, f in enumerate(model.frames) if f.name == frame]
    if not ids:
        links = [f.name for f in model.frames if f.type == pin.FrameType.BODY]
        raise ValueError(f"{where} has no frame {frame!r}; its links: {', '.join(links)}")
    return next((i for i in ids if model.frames[i].type == pin.FrameType.BODY), ids[0])


def check_serial(model: pin.Model, frame: str, parents: dict[str, str], where: str) -> tuple[str, ...]:
    """The joints to lock so that ``model`` is the serial chain from the root to ``frame``: the
    moving joints off the chain, all carried by its last link (module docstring). ValueError naming
    the frame when missing, the link where the tree branches, or a joint with nq != 1 or nq != nv."""
    last = model.frames[frame_id(model, frame, where)].parentJoint
    chain = set(model.supports[last])
    if last == 0:
        raise ValueError(f"{where}: frame {frame!r} is on the root body, no joint moves it")
    locked = []
    for j in range(1, model.njoints):
        if j in chain:
            joint = model.joints[j]
            if joint.nq != 1 or joint.nv != 1:
                kind = joint.shortname()
                raise ValueError(
                    f"{where}: joint {model.names[j]!r} ({kind}) has {joint.nq} positions and "
                    f"{joint.nv} velocities; only 1-DoF revolute or prismatic joints are supported"
                )
            continue
        branch = j
        while model.parents[branch] not in chain:
            branch = model.parents[branch]
        if model.parents[branch] != last:
            link = parents.get(model.names[branch], model.names[model.parents[branch]])
            raise ValueError(
                f"{where}: not a serial arm: the tree branches at link {link!r} (joint {model.names[branch]!r} "
                f"leaves the chain to frame {frame!r} there)"
            )
        locked.append(model.names[j])
    return tuple(locked)


def load_robot(robot: str | Robot, urdf: str | Path | None = None, payload_mass: float = 0.0) -> RobotModel:
    """Build ``robot`` (a catalogue name or an entry; from ``urdf`` when given), locked joints
    removed, with a payload.

    The payload is a point mass at the end-effector frame, added to the inertia of the body
    that carries it.
    """
    entry = _entry(robot)
    spec, name = entry.spec, entry.name
    path = Path(urdf) if urdf is not None else urdf_path(entry)
    if not path.is_file():
        raise ValueError(f"URDF of robot {name!r} not found at {path}")
    model, _ = read_urdf(path)
    if spec.locked_joints:
        missing = [j for j in spec.locked_joints if not model.existJointName(j)]
        if missing:
            raise ValueError(f"robot {name!r}: its URDF {path} has no joint {missing[0]!r} to lock")
        locked = [model.getJointId(j) for j in spec.locked_joints]
        model = pin.buildReducedModel(model, locked, pin.neutral(model))
    ee = frame_id(model, spec.end_effector, f"robot {name!r}")
    if len(spec.q_home) != model.nq:
        raise ValueError(f"robot {name!r}: q_home has {len(spec.q_home)} entries for {model.nq} joints")
    add_payload(model, ee, payload_mass)
    return RobotModel(spec=spec, model=model, end_effector_id=ee, entry=entry)


#: a robot's name: it becomes part of FMU model names (Arm_<name>) and Python identifiers
NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*")


def robot_from_urdf(path: str | Path, end_effector: str, name: str | None = None) -> Robot:
    """A :class:`~fmu_sources.interface.catalogue.Robot` for the serial arm of the URDF at ``path`` whose
    controlled point is frame ``end_effector``, named ``name`` (default: the file's stem).

    Joints off the chain are locked (:func:`check_serial`), the start posture, the goal and the
    wrist gains (K_o, D_o, D_null: :func:`plant.posture.wrist_gains`) are chosen by
    :mod:`plant.posture`, the other controller defaults are
    :func:`fmu_sources.interface.catalogue.arm_controller_defaults`; the description states them. ValueError
    naming the file, the frame, the branching link or the name when they do not fit.
    """
    path = Path(path).resolve()
    name = path.stem if name is None else name
    if not NAME.fullmatch(name) or name in catalogue.ROBOTS:
        taken = " (a catalogue robot has it)" if name in catalogue.ROBOTS else ""
        raise ValueError(
            f"robot name {name!r} is not allowed{taken}: a letter, then letters, digits or _ (give another name)"
        )
    model, parents = read_urdf(path)
    where = f"URDF {path}"
    locked = check_serial(model, end_effector, parents, where)
    if locked:
        try:
            model = pin.buildReducedModel(model, [model.getJointId(j) for j in locked], pin.neutral(model))
        except ValueError as err:  # e.g. a joint and a link of the same name
            raise ValueError(f"{where}: Pinocchio cannot lock {', '.join(locked)}: {err}") from None
    ee = frame_id(model, end_effector, where)
    q_home = tuple(round(x, 6) for x in posture.choose_home(model, ee).q)
    home = posture.describe(model, ee, q_home)
    goal = posture.choose_goal(model, ee, home)
    wrist = posture.wrist_gains(model, ee, q_home)
    description = (
        f"{name}: {model.nq} joints of {path.name}, controlled frame {end_effector}"
        + (f", locked {', '.join(locked)}" if locked else "")
        + f"; start posture (sigma_min(J) = {home.sigma_min:.3f}, limit margin {home.limit_margin:.2f} of the"
        " range, tool down), goal and wrist gains chosen by plant.posture"
    )
    spec = RobotSpec(name, description, str(path), end_effector, locked, q_home)
    return Robot(spec, catalogue.arm_controller_defaults(goal, (wrist["K_o"], wrist["D_o"], wrist["D_null"])))


def add_payload(model: pin.Model, frame_id: int, mass: float) -> None:
    """Add a point mass ``mass`` (kg) at frame ``frame_id`` to the inertia of its parent joint."""
    if not (mass >= 0.0 and np.isfinite(mass)):
        raise ValueError(f"payload_mass must be a finite number >= 0, got {mass!r}")
    if mass == 0.0:
        return
    frame = model.frames[frame_id]
    point = pin.Inertia(mass, np.zeros(3), np.zeros((3, 3)))
    model.inertias[frame.parentJoint] = model.inertias[frame.parentJoint] + frame.placement.act(point)
