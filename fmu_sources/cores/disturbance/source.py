"""The disturbance / contact force source: F and M = sums of the enabled terms of ``terms``.

Inputs p[1..3] (m) and v[1..3] (m/s) of the end effector, outputs F[1..3] (N) and M[1..3] (N.m),
the force and the moment on the end effector in world axes. F depends directly on p and v (direct
feedthrough) and on t, M on t only; the only internal state is the holding hand's latched grab
point. :class:`ReadableDisturbanceSource` computes the outputs by the terms' own ``add``, and
:class:`DisturbanceSource`, its compiled twin, by one kernel (:mod:`fmu_sources.compiled.disturbance`):
the same numbers (docs/compiled-cores.md).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from fmu_sources.compiled.disturbance import (
    HAND,
    MOMENT,
    PULSE,
    SINUSOID,
    STATE_SIZE,
    TABLE,
    WALL,
    WEIGHT,
    disturbance_outputs,
    hand_observe,
)
from fmu_sources.cores.disturbance.terms import (
    ForceTable,
    HalfSinePulse,
    HoldingHand,
    Sinusoid,
    SwitchedMoment,
    SwitchedWeight,
    Wall,
)
from fmu_sources.interface import checks
from fmu_sources.interface.declarations import Variable, real, string, vector

#: A time far beyond any simulation: the default release time of the hand (s).
NEVER = 1.0e9


@dataclass(frozen=True)
class Term:
    """One term of the disturbance: its name, the class that computes it (built from its parameters'
    values, in this order), its declared parameters (``<term>_<quantity>``, switching times
    ``<term>_on`` / ``<term>_off``), the offset of its constants in the compiled kernel's work array
    (:mod:`fmu_sources.compiled.disturbance`) and the output it adds to (``F`` or ``M``).

    A new term is one entry of :data:`TERMS` here, its ``add``/``packed`` class in ``terms``, and its
    arithmetic in the compiled kernel and in ``fmu_sources/native/disturbance.c``.
    """

    name: str
    make: Callable[..., object]
    parameters: tuple[Variable, ...]
    offset: int
    output: str


#: every term, in the order of the FMU's parameters
TERMS: tuple[Term, ...] = (
    Term(
        "sinusoid",  # constant + sinusoid F0 + A sin(omega t + phi) (paper Fig. 2)
        Sinusoid,
        (
            vector(
                "sine_F0",
                "parameter",
                3,
                "Constant force F0 of F0 + A sin(omega t + phi)",
                "N",
                unbounded="a force in the world frame, either sign",
            ),
            vector(
                "sine_A",
                "parameter",
                3,
                "Sinusoid amplitude A of F0 + A sin(omega t + phi)",
                "N",
                unbounded="a force in the world frame, either sign",
            ),
            real("sine_omega", "parameter", "Sinusoid angular frequency omega", "rad/s", 0.0, min=0.0),
            real("sine_phi", "parameter", "Sinusoid phase phi", "rad", 0.0, unbounded="a phase: any angle"),
        ),
        SINUSOID,
        "F",
    ),
    Term(
        "pulse",  # half-sine force pulse (paper Figs. 6, 13)
        HalfSinePulse,
        (
            vector(
                "pulse_F",
                "parameter",
                3,
                "Peak of the half-sine pulse F sin(pi (t - t0) / T) (zero: off)",
                "N",
                unbounded="a force in the world frame, either sign",
            ),
            real(
                "pulse_on",
                "parameter",
                "Pulse start time t0",
                "s",
                0.0,
                unbounded="a time: any instant, before or after the run",
            ),
            real("pulse_duration", "parameter", "Pulse duration T (> 0)", "s", 1.0, min=0.0, min_exclusive=True),
        ),
        PULSE,
        "F",
    ),
    Term(
        "weight",  # payload weight -m g along z, switched on (paper Fig. 11)
        SwitchedWeight,
        (
            real(
                "weight_mass", "parameter", "Mass whose weight -m g along z acts from weight_on (0: off)", "kg", min=0.0
            ),
            real(
                "weight_on",
                "parameter",
                "Time the weight is put on",
                "s",
                0.0,
                unbounded="a time: any instant, before or after the run",
            ),
            real(
                "weight_g",
                "parameter",
                "Gravitational acceleration g for the weight m g",
                "m/s2",
                9.81,
                min=0.0,
                nominal=9.81,
            ),
        ),
        WEIGHT,
        "F",
    ),
    Term(
        "hand",  # holding hand: a spring-damper to the grab point (paper Figs. 11-12)
        HoldingHand,
        (
            real(
                "hand_stiffness",
                "parameter",
                "Hand spring to the grab point (0 with zero damping: off)",
                "N/m",
                min=0.0,
            ),
            real("hand_damping", "parameter", "Hand damping", "N.s/m", min=0.0),
            real(
                "hand_on",
                "parameter",
                "Time the hand grabs (latches the grab point p)",
                "s",
                0.0,
                unbounded="a time: any instant, before or after the run",
            ),
            real(
                "hand_off",
                "parameter",
                "Time the hand lets go (> hand_on)",
                "s",
                NEVER,
                unbounded="a time after hand_on",
            ),
        ),
        HAND,
        "F",
    ),
    Term(
        "wall",  # wall: unilateral contact with a plane
        Wall,
        (
            real("wall_stiffness", "parameter", "Wall contact stiffness (0: off)", "N/m", min=0.0),
            real("wall_damping", "parameter", "Wall contact damping", "N.s/m", min=0.0),
            vector(
                "wall_point",
                "parameter",
                3,
                "A point on the wall plane",
                "m",
                unbounded="a position in the world frame",
            ),
            vector(
                "wall_normal",
                "parameter",
                3,
                "Wall normal, into free space (normalized)",
                "1",
                (0.0, 0.0, 1.0),
                unbounded="a direction, normalized: any non-zero vector",
            ),
        ),
        WALL,
        "F",
    ),
    Term(
        "table",  # CSV table t,Fx,Fy,Fz, linear interpolation
        ForceTable.from_file,
        (string("table_file", "CSV file t,Fx,Fy,Fz (s, N), linear interpolation, held outside (empty: off)"),),
        TABLE,
        "F",
    ),
    Term(
        "moment",  # constant moment switched on and off
        SwitchedMoment,
        (
            vector(
                "moment_M0",
                "parameter",
                3,
                "Constant moment M0 on the end effector, world axes, for moment_on <= t < moment_off (zero: off)",
                "N.m",
                unbounded="a moment in the world frame, either sign",
            ),
            real(
                "moment_on",
                "parameter",
                "Time the moment M0 is switched on",
                "s",
                0.0,
                unbounded="a time: any instant, before or after the run",
            ),
            real(
                "moment_off",
                "parameter",
                "Time the moment M0 is switched off (> moment_on)",
                "s",
                NEVER,
                unbounded="a time after moment_on",
            ),
        ),
        MOMENT,
        "M",
    ),
)


def default_params(declarations: list[Variable]) -> dict:
    """{base name: start value} of the parameters in ``declarations`` (vectors as numpy arrays)."""
    params = {}
    for var in declarations:
        if var.causality != "parameter":
            continue
        params[var.name] = np.array(var.element_starts(), dtype=float) if var.size else var.start
    return params


class ReadableDisturbanceSource:
    """F = F_sinusoid + F_pulse + F_weight + F_hand + F_wall + F_table, M = M_switched (each off unless set).

    Follows the core protocol of ``fmu_sources.interface.declarations``; u = (p, v), y = (F, M). For callers of
    the layout before M, y may be F alone. The readable twin (docs/compiled-cores.md): the outputs by
    the terms' ``add`` methods on Python floats; :class:`DisturbanceSource` computes them compiled.
    """

    #: Which inputs each output depends on (for the FMU's ModelStructure).
    output_dependencies = {"F": ("p", "v"), "M": ()}

    @staticmethod
    def declarations() -> list[Variable]:
        """Inputs p, v; outputs F, M; the parameters of the six force terms and the moment term, in this order."""
        return [
            vector("p", "input", 3, "End-effector position, world frame", "m"),
            vector("v", "input", 3, "End-effector linear velocity, world frame", "m/s"),
            vector("F", "output", 3, "Force on the end effector, world frame (sum of the enabled terms)", "N"),
            vector("M", "output", 3, "Moment on the end effector, world axes (sum of the enabled moment terms)", "N.m"),
            *(var for term in TERMS for var in term.parameters),
        ]

    @classmethod
    def default_params(cls) -> dict:
        """The declared start values of every parameter: all terms off."""
        return default_params(cls.declarations())

    def __init__(self, params: dict | None = None) -> None:
        p = checks.checked_parameters(self.declarations(), params or {})
        self.params = p
        #: {term name: the term, None for a table that is off}, in the order of :data:`TERMS`
        self.terms = {term.name: term.make(*(p[var.name] for var in term.parameters)) for term in TERMS}
        on = [(term, self.terms[term.name]) for term in TERMS if self.terms[term.name] is not None]
        on = [(term, made) for term, made in on if made.enabled]
        self._adders = tuple(made.add for term, made in on if term.output == "F")
        self._moment_adders = tuple(made.add for term, made in on if term.output == "M")
        self.hand = self.terms["hand"]
        self._hand_on = self.hand.enabled
        self._f = [0.0, 0.0, 0.0]
        self._m = [0.0, 0.0, 0.0]
        self._pack()

    def _pack(self) -> None:
        """Pack the checked terms for the compiled kernel: nothing here (the compiled twin's)."""

    def _made(self) -> list[tuple[Term, object]]:
        return [(term, self.terms[term.name]) for term in TERMS]

    @property
    def enabled_terms(self) -> list[str]:
        """Names of the terms that contribute."""
        return [term.name for term, made in self._made() if made is not None and made.enabled]

    def outputs(self, t: float, u: np.ndarray, y: np.ndarray) -> None:
        """y[:] = (F(t, p, v), M(t)) with u = (p, v) (y of 3 entries: F alone), by the enabled terms'
        ``add`` on Python floats; latches the hand's grab point at its first t >= hand_on."""
        pv = self._checked_input(u).tolist()
        f = self._f
        f[0] = f[1] = f[2] = 0.0
        for add in self._adders:
            add(t, pv, f)
        y[0] = f[0]
        y[1] = f[1]
        y[2] = f[2]
        if len(y) > 3:
            m = self._m
            m[0] = m[1] = m[2] = 0.0
            for add in self._moment_adders:
                add(t, pv, m)
            y[3] = m[0]
            y[4] = m[1]
            y[5] = m[2]

    @staticmethod
    def _checked_input(u) -> np.ndarray:
        """u as a float array of 6 entries (p, v), else ValueError."""
        u = np.asarray(u, dtype=float).reshape(-1)
        if u.shape[0] != 6:
            raise ValueError(f"disturbance input u must have 6 entries (p, v), got {u.shape[0]}")
        return u

    def step(self, t: float, h: float, u: np.ndarray) -> None:
        """Nothing to integrate; an evaluation at (t, u) for the hand latch, as outputs() does."""
        if self._hand_on:
            self.hand.observe(t, self._checked_input(u).tolist())

    def force(self, t: float, p, v=(0.0, 0.0, 0.0)) -> np.ndarray:
        """F at (t, p, v) as a new array (convenience; an evaluation like outputs())."""
        y = np.zeros(3)
        self.outputs(t, np.concatenate([np.asarray(p, float).reshape(3), np.asarray(v, float).reshape(3)]), y)
        return y

    def moment_at(self, t: float) -> np.ndarray:
        """M at t as a new array (convenience; M depends on t only)."""
        m = [0.0, 0.0, 0.0]
        for add in self._moment_adders:
            add(t, [], m)
        return np.array(m)

    def get_state(self) -> list[float]:
        """[hand latched (0/1), p_grab x, y, z]."""
        return self.hand.get_state()

    def set_state(self, state: list[float]) -> None:
        self.hand.set_state(state)  # checks it

    def reset(self) -> None:
        """Back to the state before any evaluation (the hand not yet grabbed)."""
        self.hand.reset()


class DisturbanceSource(ReadableDisturbanceSource):
    """The disturbance of :class:`ReadableDisturbanceSource`, its outputs and the hand's latch computed
    by one compiled kernel (:mod:`fmu_sources.compiled.disturbance`) over the terms' packed constants:
    the same numbers. Construction, validation and the terms are the readable twin's."""

    def _pack(self) -> None:
        """``_work``: [hand latched, p_grab (3), table segment hint] (zero), then every term's
        ``packed()`` at its offset (a table that is off: [0, 0])."""
        values = {term.offset: made.packed() if made is not None else [0.0, 0.0] for term, made in self._made()}
        self._work = np.zeros(max(offset + len(v) for offset, v in values.items()))
        for offset, v in values.items():
            self._work[offset : offset + len(v)] = v
        self._hand_t_on = self.hand.on

    def outputs(self, t: float, u: np.ndarray, y: np.ndarray) -> None:
        """y[:] = (F(t, p, v), M(t)) with u = (p, v) (y of 3 entries: F alone); latches the hand's grab
        point at its first t >= hand_on."""
        if u.__class__ is not np.ndarray or u.shape[0] != 6 or y.shape[0] < 3:
            u = self._checked_input(u)
            if y.shape[0] < 3:
                raise ValueError(f"disturbance output y must have 3 (F) or 6 (F, M) entries, got {y.shape[0]}")
        disturbance_outputs(t, self._work, u, y)

    def step(self, t: float, h: float, u: np.ndarray) -> None:
        """Nothing to integrate; an evaluation at (t, u) for the hand latch, as outputs() does."""
        if self._hand_on:
            latched = self._work[0] != 0.0
            if (not latched) if t >= self._hand_t_on else latched:  # the latch changes
                if u.__class__ is not np.ndarray or u.shape[0] != 6:
                    u = self._checked_input(u)
                hand_observe(t, self._work, u)

    def get_state(self) -> list[float]:
        """[hand latched (0/1), p_grab x, y, z]."""
        return self._work[:4].tolist()

    def set_state(self, state: list[float]) -> None:
        self.hand.set_state(state)  # checks it
        self._work[:4] = self.hand.get_state()

    def reset(self) -> None:
        """Back to the state before any evaluation (the hand not yet grabbed)."""
        self.hand.reset()
        self._work[:STATE_SIZE] = 0.0
