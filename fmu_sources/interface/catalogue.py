"""The catalogue: every robot and every FMU of dmp-cosim, in one place.

A robot entry (:class:`Robot`) holds the plant's data for the robot, a :class:`RobotSpec` (URDF,
end-effector frame, locked joints, home posture), and the defaults of its
``CoupledDmpController_<robot>`` (law, gains, DMP time scale, phase stop, goal).
The FMUs (:class:`Fmu`) are CoupledDmp, Disturbance and GoalStep, which need no robot, and per robot one
FMU of each :data:`ROBOT_FAMILIES` entry: ``CoupledDmpController_<robot>`` and ``Arm_<robot>``.

Adding a robot is one :class:`Robot` entry in the table below (:data:`ROBOTS`) plus its URDF
(in ``plant/urdf/``, or a path under example-robot-data): the build, the in-process runner, the
CLI's robot list and the scenarios read this module. A plain ``dmp-cosim build`` builds the
:data:`DEFAULT_ROBOTS` (what :func:`fmus` returns without an argument); every other entry is built
by name (``dmp-cosim build --robot ur5``, or a scenario that uses it). A robot from any URDF is a
:class:`Robot` made at run time (``plant.robots.robot_from_urdf``), never added to this table: the
build writes it into its FMUs (:func:`robot_to_dict`, ``resources/robots/<robot>.json``) and the
FMUs read it back (:func:`robot_from_dict`), so they run where nothing registered it.

Data only: skin and core classes are named ``"module:Class"`` and imported only by
:meth:`Fmu.skin_class` and :meth:`Fmu.core_class`, so this module imports nothing of the project,
nor pythonfmu, fmpy or Pinocchio; it is importable inside every FMU and cheap for the CLI.
Direction: ``plant`` takes its robots' data from here, reading only :attr:`Robot.spec` (the
loading, :func:`plant.robots.load_robot`, stays in ``plant``, which knows nothing of controllers);
``fmu_sources.cores.controller.controller_defaults`` reads :attr:`Robot.controller`.
"""

from __future__ import annotations

import importlib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType


@dataclass(frozen=True)
class RobotSpec:
    """How to build one robot (``plant.robots.load_robot``): its URDF, controlled point, locked
    joints and home posture."""

    name: str
    description: str
    #: file name in plant/urdf/ for the project's robots, a path under example-robot-data, or (a
    #: robot from any URDF) the file's absolute path
    urdf: str
    end_effector: str  # frame whose origin is the controlled point p
    locked_joints: tuple[str, ...] = ()
    q_home: tuple[float, ...] = ()
    from_example_robot_data: bool = False


@dataclass(frozen=True)
class Robot:
    """One robot: the plant's data (``spec``) and the controller's defaults for it (``controller``)."""

    spec: RobotSpec
    #: defaults of the CoupledDmpController_<robot> parameters (the rest: the CoupledDmp defaults)
    controller: Mapping[str, object] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "controller", MappingProxyType(dict(self.controller)))

    @property
    def name(self) -> str:
        return self.spec.name


#: what every FMU's core imports: numpy, and numba (the compiled kernels) with the scipy it loads for its BLAS
COMPILED_CORE_PACKAGES = ("numpy", "scipy", "numba")


@dataclass(frozen=True)
class Fmu:
    """One FMU: its model name, its skin (the pythonfmu slave class), the core the skin wraps, its robot."""

    model_name: str
    skin: str  # "module:Class" of the skin, the slave base class (fmu_sources.skins)
    core: str  # "module:Class" of the core: ``Core(params)``, or ``Core(robot, params)`` with a robot
    robot: str = ""  # catalogue robot, "" for a robot-independent FMU
    #: Python packages the FMU imports beyond the standard library (checked at instantiation); numba, for the
    #: compiled cores (fmu_sources.compiled), imports scipy (its BLAS)
    requires: tuple[str, ...] = COMPILED_CORE_PACKAGES

    @property
    def skin_module(self) -> str:
        return self.skin.partition(":")[0]

    @property
    def skin_name(self) -> str:
        return self.skin.partition(":")[2]

    def skin_class(self) -> type:
        """The skin class (imports pythonfmu)."""
        return load_class(self.skin)

    def core_class(self) -> type:
        """The core class (numpy, Pinocchio for the robot FMUs)."""
        return load_class(self.core)


@dataclass(frozen=True)
class RobotFamily:
    """An FMU made once per robot: model name ``<prefix>_<robot>``."""

    prefix: str
    skin: str
    core: str
    requires: tuple[str, ...] = COMPILED_CORE_PACKAGES

    def for_robot(self, robot: str) -> Fmu:
        return Fmu(f"{self.prefix}_{robot}", self.skin, self.core, robot, self.requires)


#: the FMUs that need no robot
ROBOT_INDEPENDENT: tuple[Fmu, ...] = (
    Fmu(
        "CoupledDmp",
        "fmu_sources.skins.coupled_dmp:CoupledDmpSkin",
        "fmu_sources.cores.coupled_dmp:ReferenceGenerator",
    ),
    Fmu(
        "Disturbance",
        "fmu_sources.skins.disturbance:DisturbanceSkin",
        "fmu_sources.cores.disturbance:DisturbanceSource",
    ),
    Fmu("GoalStep", "fmu_sources.skins.goal_step:GoalStepSkin", "fmu_sources.cores.goal_step:GoalStep"),
)

#: the FMUs built for every robot
ROBOT_FAMILIES: tuple[RobotFamily, ...] = (
    RobotFamily(
        "CoupledDmpController",
        "fmu_sources.skins.controller:ControllerSkin",
        "fmu_sources.cores.controller:ControllerCore",
        (*COMPILED_CORE_PACKAGES, "pinocchio"),
    ),
    RobotFamily("Arm", "fmu_sources.skins.arm:ArmSkin", "plant.arm:ArmModel", (*COMPILED_CORE_PACKAGES, "pinocchio")),
)

#: Sec. V of the paper: Panda goal = p0 + (0.35, -0.13, 0.23) m, the paper's displacement, from
#: p0 = (0.2, 0.065, 0.33) m with the hand pointing down; also a well-conditioned straight move
#: from the Panda's q_home (p = (0.307, 0, 0.487) m). Smallest singular value of J along both
#: lines >= 0.11.
PANDA_GOAL = (0.55, -0.065, 0.56)

# Controller defaults. K_o, D_o, D_null: stiff wrist orientation, light self-motion damping. The
# Panda's sampled closed loop with them is stable at h = 1 ms and 2 ms (spectral radius of the
# linearised one-step map 0.9986 / 0.9972, the neutral self-motion position aside); the limit is
# the hand's small rotational inertia (joint 7: 6.7e-3 kg m2): D_o >= 15 N.m.s/rad is unstable at
# 1 ms (>= 10 at 2 ms), D_null = 10 too with inverse_dynamics. jacobian_transpose needs a slow
# enough DMP (tau >~ 8 s on the Panda, see fmu_sources.cores.impedance.JacobianTransposePd).
#: the Sec. V controller of the Panda, also the default of every arm without hand-set gains
SEC_V_CONTROLLER: Mapping[str, object] = MappingProxyType(
    {
        "law": "jacobian_transpose",
        "K_d": 200.0,  # eq. (10)'s gains, used only under law = "inverse_dynamics"
        "D_d": 40.0,
        "Lambda_d": 1.0,
        "K_p": 200.0,
        "D_p": 40.0,
        "K_o": 50.0,
        "D_o": 5.0,
        "D_null": 1.0,
        "nominal_payload_mass": 0.0,
        "tau_dmp": 10.0,
        "a_sig": 500.0,
        "c_sig": 0.05,
    }
)


def arm_controller_defaults(
    goal: tuple[float, float, float], wrist: tuple[float, float, float] = (50.0, 5.0, 1.0)
) -> dict[str, object]:
    """The controller defaults of an arm without hand-set ones: :data:`SEC_V_CONTROLLER` (the
    Panda's law, gains, DMP time scale and phase stop) with the goal ``goal`` and the wrist gains
    ``wrist`` = (K_o, D_o, D_null)."""
    K_o, D_o, D_null = (float(x) for x in wrist)
    return {**SEC_V_CONTROLLER, "K_o": K_o, "D_o": D_o, "D_null": D_null, "g": tuple(float(x) for x in goal)}


def robot(name: str) -> Robot:
    """The robot ``name``; ValueError naming it and the known robots otherwise."""
    if not isinstance(name, str) or name not in ROBOTS:
        raise ValueError(f"unknown robot {name!r}; known robots: {', '.join(ROBOTS)}")
    return ROBOTS[name]


def _erd_arm(
    name: str,
    description: str,
    urdf: str,
    end_effector: str,
    q_home: tuple[float, ...],
    goal: tuple[float, float, float],
    wrist: tuple[float, float, float],
    locked: tuple[str, ...] = (),
) -> Robot:
    """An arm of example-robot-data with the Sec. V controller, its ``wrist`` gains (K_o, D_o,
    D_null) lowered where its light wrist needs it. Its q_home, goal and wrist gains are those
    ``plant.posture`` chooses (``plant.robots.robot_from_urdf`` on the same URDF and frame gives
    them again; tests/fmus/test_robots.py checks it), its locked joints those off the chain."""
    stated = "; start posture, goal and wrist gains chosen by plant.posture (example-robot-data)"
    spec = RobotSpec(name, description + stated, urdf, end_effector, locked, q_home, from_example_robot_data=True)
    return Robot(spec, arm_controller_defaults(goal, wrist))


_ENTRIES: tuple[Robot, ...] = (
    Robot(
        RobotSpec(
            name="cartesian3",
            description="1 kg point mass on three prismatic joints x, y, z (massless carriages): Lambda_p = I",
            urdf="cartesian3.urdf",
            end_effector="tcp",
            q_home=(0.0, -0.2, -0.2),
        ),
        controller={
            "law": "inverse_dynamics",
            "K_d": 100.0,
            "D_d": 20.0,
            "Lambda_d": 1.0,  # = the point mass's operational inertia: eq. (10) realised exactly
            "K_p": 100.0,  # the Sec. V law's gains, used only under law = "jacobian_transpose"
            "D_p": 20.0,
            "K_o": 50.0,
            "D_o": 5.0,
            "D_null": 1.0,
            "nominal_payload_mass": 0.0,
            "tau_dmp": 4.0,  # the paper's Sec. IV demonstration lasts 4 s
            "a_sig": 300.0,
            "c_sig": 0.13,
            "g": (0.4, 0.2, 0.2),  # the Sec. IV goal, from p0 = q_home
        },
    ),
    Robot(
        RobotSpec(
            name="panda",
            description="Franka Emika Panda, 7 revolute joints, fingers locked (example-robot-data)",
            urdf="panda_description/urdf/panda.urdf",
            end_effector="panda_hand_tcp",
            locked_joints=("panda_finger_joint1", "panda_finger_joint2"),
            q_home=(0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398),
            from_example_robot_data=True,
        ),
        controller={**SEC_V_CONTROLLER, "g": PANDA_GOAL},
    ),
    *(
        _erd_arm(*arm)
        for arm in (
            (
                "ur3",
                "Universal Robots UR3, 6 revolute joints",
                "ur_description/urdf/ur3_robot.urdf",
                "tool0",
                (1.411774, -1.343306, -1.851515, -1.25699, 1.441481, -1.37786),
                (-0.0165, -0.293, 0.4176),
                (6.6, 0.66, 1.0),  # K_o, D_o, D_null
            ),
            (
                "ur5",
                "Universal Robots UR5, 6 revolute joints",
                "ur_description/urdf/ur5_robot.urdf",
                "tool0",
                (-1.060856, 0.54297, -1.951553, -0.574414, -1.647354, 0.053383),
                (0.5633, -0.5038, 0.3551),
                (50.0, 5.0, 1.0),  # K_o, D_o, D_null
            ),
            (
                "ur10",
                "Universal Robots UR10, 6 revolute joints",
                "ur_description/urdf/ur10_robot.urdf",
                "tool0",
                (-1.060856, 0.54297, -1.951553, -0.574414, -1.647354, 0.053383),
                (0.7999, -0.6947, 0.5301),
                (4.2, 0.42, 1.0),  # K_o, D_o, D_null
            ),
            (
                "kinova",
                "Kinova Jaco j2s6s200, 6 revolute joints (3 continuous: read as revolute, +-2 pi), fingers fixed",
                "kinova_description/robots/kinova.urdf",
                "j2s6s200_end_effector",
                (2.352331, 1.87317, 1.451229, 0.253448, 2.266304, 0.719955),
                (-0.0238, -0.3977, 1.0777),
                (6.2, 0.62, 1.0),  # K_o, D_o, D_null
            ),
            (
                "xarm7",
                "UFactory xArm7, 7 revolute joints",
                "xarm_description/urdf/xarm7.urdf",
                "link_eef",
                (-0.738652, 0.395506, 0.056027, 0.898914, -0.298058, 0.522554, 0.619648),
                (0.5727, -0.2144, 0.2915),
                (0.98, 0.098, 0.02),  # K_o, D_o, D_null
            ),
            (
                "z1",
                "Unitree Z1, 6 revolute joints, gripper locked",
                "z1_description/urdf/z1.urdf",
                "gripperStator",
                (1.227459, 1.850557, -1.056636, 0.351724, -0.085398, 1.336723),
                (0.2961, 0.2743, 0.2793),
                (5.5, 0.55, 1.0),  # K_o, D_o, D_null
                ("jointGripper",),
            ),
        )
    ),
)

#: the robots by name
ROBOTS: Mapping[str, Robot] = MappingProxyType({entry.name: entry for entry in _ENTRIES})
#: the robots a plain ``dmp-cosim build`` builds (the paper's two); the others are built by name
DEFAULT_ROBOTS: tuple[str, ...] = ("cartesian3", "panda")


def robot_names() -> tuple[str, ...]:
    """The catalogue's robots, in catalogue order."""
    return tuple(ROBOTS)


def fmus(robots: Iterable[str | Robot] | None = None) -> tuple[Fmu, ...]:
    """The FMUs for ``robots`` (default: :data:`DEFAULT_ROBOTS`; each named once; a :class:`Robot`
    entry stands for a robot made at run time): the robot-independent ones, then per robot one of
    each family; an unknown robot name is a ValueError naming it."""
    given = DEFAULT_ROBOTS if robots is None else tuple(robots)
    names = tuple(dict.fromkeys(r.name if isinstance(r, Robot) else robot(r).name for r in given))
    return ROBOT_INDEPENDENT + tuple(family.for_robot(name) for name in names for family in ROBOT_FAMILIES)


def all_fmus() -> tuple[Fmu, ...]:
    """The FMUs of every catalogue robot (the defaults first)."""
    return fmus(DEFAULT_ROBOTS + robot_names())


def fmu(model_name: str) -> Fmu:
    """The FMU ``model_name`` (of any catalogue robot); ValueError naming it and the known model names otherwise."""
    by_name = {entry.model_name: entry for entry in all_fmus()}
    if model_name not in by_name:
        raise ValueError(f"unknown FMU model {model_name!r}; known models: {', '.join(by_name)}")
    return by_name[model_name]


def load_class(reference: str) -> type:
    """The class named ``"module:Class"``; ValueError naming the reference when it cannot be imported."""
    module, _, name = reference.partition(":")
    try:
        return getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError) as err:
        raise ValueError(f"catalogue class {reference!r} cannot be loaded: {err}") from None


def robot_to_dict(entry: Robot) -> dict[str, object]:
    """``entry`` as plain JSON data (tuples as lists): what an FMU carries in ``resources/robots/<robot>.json``."""
    spec = entry.spec
    return {
        "spec": {
            "name": spec.name,
            "description": spec.description,
            "urdf": spec.urdf,
            "end_effector": spec.end_effector,
            "locked_joints": list(spec.locked_joints),
            "q_home": list(spec.q_home),
            "from_example_robot_data": spec.from_example_robot_data,
        },
        "controller": {k: list(v) if isinstance(v, tuple) else v for k, v in entry.controller.items()},
    }


def robot_from_dict(doc: Mapping[str, object]) -> Robot:
    """The :class:`Robot` :func:`robot_to_dict` wrote (lists back to tuples); ValueError naming a
    missing or unknown key."""
    try:
        spec = dict(doc["spec"])
        spec["locked_joints"] = tuple(spec["locked_joints"])
        spec["q_home"] = tuple(float(x) for x in spec["q_home"])
        controller = {k: tuple(v) if isinstance(v, list) else v for k, v in dict(doc["controller"]).items()}
        return Robot(RobotSpec(**spec), controller)
    except (KeyError, TypeError) as err:
        raise ValueError(f"robot description is not a dmp-cosim robot (spec, controller): {err}") from None
