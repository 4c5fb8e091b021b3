"""Every core whose per-step arithmetic has several implementations, in one registry.

One convention (docs/compiled-cores.md): the readable twin ``ReadableX`` (numpy and Python floats,
the equation in its docstring) is the specification; the compiled twin ``X`` is its subclass, and
overrides only the per-step methods with calls into ``fmu_sources/compiled``, and the two hooks of
the readable constructor: ``_allocate`` (the state arrays, before the model is set) and ``_pack``
(the checked parameters packed for the kernels, at its end). Construction and validation are the
readable twin's, inherited, so the two cannot disagree on what they accept; the constructor and
every per-step method have one signature.
The C of the standalone flavour reproduces the readable twin too (its files are named here; the
tests drive it through ctypes).

``tests/unit/test_twins.py`` runs every registered pair on the same seeded inputs and checks the
convention itself (subclass, signatures, shared validation).
"""

from __future__ import annotations

from dataclasses import dataclass

from fmu_sources.cores.disturbance.source import DisturbanceSource, ReadableDisturbanceSource
from fmu_sources.cores.impedance import (
    InverseDynamicsImpedance,
    JacobianTransposePd,
    ReadableInverseDynamicsImpedance,
    ReadableJacobianTransposePd,
)
from fmu_sources.dmp.coupled import CoupledDmp
from fmu_sources.dmp.coupled_readable import ReadableCoupledDmp
from fmu_sources.dmp.quaternion import CoupledQuaternionDmp, ReadableCoupledQuaternionDmp
from plant.arm import ArmModel, ReadableArmModel


@dataclass(frozen=True)
class Twins:
    """One core's implementations: ``readable`` (the specification), ``compiled`` (numba), the C files
    that reproduce it (``fmu_sources/native``, ``plant/native``) and the test that drives them
    against the readable twin through ctypes, and the methods the compiled twin overrides."""

    name: str
    readable: type
    compiled: type
    c_files: tuple[str, ...]
    per_step: tuple[str, ...]
    c_test: str


TWINS: tuple[Twins, ...] = (
    Twins(
        "coupled DMP (eqs. 3, 4, 8, 9)",
        ReadableCoupledDmp,
        CoupledDmp,
        ("fmu_sources/native/coupled_dmp.c", "fmu_sources/native/kernels.c", "fmu_sources/native/canonical.c"),
        ("_allocate", "evaluate", "step", "set_model", "reset", "set_state"),
        "tests/unit/test_native_dmp.py",
    ),
    Twins(
        "quaternion DMP pair (Ude et al. 2014, coupled like eq. 9)",
        ReadableCoupledQuaternionDmp,
        CoupledQuaternionDmp,
        ("fmu_sources/native/pose_dmp.c", "fmu_sources/native/rotation.c"),
        ("measure", "rates", "step", "set_model", "reset"),
        "tests/unit/test_native_pose.py",
    ),
    Twins(
        "Jacobian-transpose PD (Sec. V)",
        ReadableJacobianTransposePd,
        JacobianTransposePd,
        ("fmu_sources/native/impedance.c",),
        ("_pack", "update", "torque", "reset", "hold_orientation", "track_orientation"),
        "tests/unit/test_native_impedance.py",
    ),
    Twins(
        "inverse-dynamics impedance (eq. 10)",
        ReadableInverseDynamicsImpedance,
        InverseDynamicsImpedance,
        ("fmu_sources/native/impedance.c",),
        ("_pack", "update", "torque", "reset", "hold_orientation", "track_orientation"),
        "tests/unit/test_native_impedance.py",
    ),
    Twins(
        "arm: RK4 sub-steps, friction, end stops, ABA",
        ReadableArmModel,
        ArmModel,
        ("plant/native/arm.c", "plant/native/friction.c", "plant/native/end_stops.c"),
        ("_pack",),
        "tests/unit/test_native_arm.py",
    ),
    Twins(
        "disturbance: the terms' force and moment",
        ReadableDisturbanceSource,
        DisturbanceSource,
        ("fmu_sources/native/disturbance.c",),
        ("_pack", "outputs", "step", "get_state", "set_state", "reset"),
        "tests/unit/test_native_disturbance.py",
    ),
)
