"""The stand-in FMU class of an FMU whose Python packages are missing (see ``environment``).

It instantiates, writes the problem to stderr and to the FMU log (status error), answers every get
with NaN / 0 / false / "" and refuses every doStep (fmi2Discard), and never raises: an exception
inside a pythonfmu 0.7.0 callback becomes fmi2Fatal and can crash the host.
"""

from __future__ import annotations

import sys

from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Status


class UnavailableSlave(Fmi2Slave):
    """Stands in for an FMU whose Python packages are missing: says so, refuses every step."""

    problem = "a required Python package is missing"

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        try:
            print(self.problem, file=sys.stderr, flush=True)
        except Exception:
            pass
        self.log(self.problem, Fmi2Status.error)

    def exit_initialization_mode(self):
        self.log(self.problem, Fmi2Status.error)

    def do_step(self, current_time: float, step_size: float) -> bool:
        self.log(f"doStep at t = {current_time} refused: {self.problem}", Fmi2Status.error)
        return False

    def get_real(self, vrs):
        return [float("nan")] * len(vrs)

    def get_integer(self, vrs):
        return [0] * len(vrs)

    def get_boolean(self, vrs):
        return [False] * len(vrs)

    def get_string(self, vrs):
        return [""] * len(vrs)

    def set_real(self, vrs, values):
        pass

    def set_integer(self, vrs, values):
        pass

    def set_boolean(self, vrs, values):
        pass

    def set_string(self, vrs, values):
        pass

    def _get_fmu_state(self) -> dict:
        return {}

    def _set_fmu_state(self, state: dict) -> None:
        pass
