"""Every core whose per-step arithmetic has several implementations, in one registry.

One convention (docs/compiled-cores.md): the readable twin ``ReadableX`` (numpy and Python floats,
the equation in its docstring) is the specification; the compiled twin ``X`` is its subclass, and
overrides only the per-step methods (and the state they keep in packed arrays) with calls into
``fmu_sources/compiled``. Construction and validation are the readable twin's, inherited, so the two
cannot disagree on what they accept; the constructor and every per-step method have one signature.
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
    that reproduce it (``fmu_sources/native``, ``plant/native``), and the per-step methods the
    compiled twin overrides."""

    name: str
    readable: type
    compiled: type
    c_files: tuple[str, ...]
    per_step: tuple[str, ...]


TWINS: tuple[Twins, ...] = (
    Twins(
        "coupled DMP (eqs. 3, 4, 8, 9)",
        ReadableCoupledDmp,
        CoupledDmp,
        ("fmu_sources/native/coupled_dmp.c", "fmu_sources/native/kernels.c", "fmu_sources/native/canonical.c"),
        ("evaluate", "step", "set_model", "reset", "set_state"),
    ),
    Twins(
        "quaternion DMP pair (Ude et al. 2014, coupled like eq. 9)",
        ReadableCoupledQuaternionDmp,
        CoupledQuaternionDmp,
        ("fmu_sources/native/pose_dmp.c", "fmu_sources/native/rotation.c"),
        ("measure", "rates", "step", "set_model", "reset"),
    ),
    Twins(
        "Jacobian-transpose PD (Sec. V)",
        ReadableJacobianTransposePd,
        JacobianTransposePd,
        ("fmu_sources/native/impedance.c",),
        ("update", "torque", "reset", "hold_orientation", "track_orientation"),
    ),
    Twins(
        "inverse-dynamics impedance (eq. 10)",
        ReadableInverseDynamicsImpedance,
        InverseDynamicsImpedance,
        ("fmu_sources/native/impedance.c",),
        ("update", "torque", "reset", "hold_orientation", "track_orientation"),
    ),
    Twins(
        "arm: RK4 sub-steps, friction, end stops, ABA",
        ReadableArmModel,
        ArmModel,
        ("plant/native/arm.c", "plant/native/friction.c", "plant/native/end_stops.c"),
        ("_paths",),
    ),
    Twins(
        "disturbance: the terms' force and moment",
        ReadableDisturbanceSource,
        DisturbanceSource,
        ("fmu_sources/native/disturbance.c",),
        ("outputs", "step", "get_state", "set_state", "reset"),
    ),
)

#: pairs still written as siblings (two classes, their validation each its own), not yet the
#: subclass of the convention; the test fails on any other, and on a listed one that conforms
SIBLINGS = {"coupled DMP (eqs. 3, 4, 8, 9)"}
