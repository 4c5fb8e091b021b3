"""Write the example of ``dmp-cosim replay``: replay-demo.csv and replay-recording.csv (this folder).

The demonstration is a 4 s minimum-jerk motion (Flash & Hogan 1985) from (0, -0.2, -0.2) to
(0.4, 0.2, 0.2) m with a 0.08 m arc in z. The recording is the library's closed-loop rollout
(``fmu_sources.dmp.rollout``) of the CoupledDmp the FMU learns from that demonstration with its
default parameters (``fmu_sources.cores.coupled_dmp.REFERENCE_DEFAULTS``), at 250 Hz for 7 s, against a
simple robot: a first-order lag (time constant LAG_S) on the reference y, pushed PUSH_M along x
between PUSH_FROM_S and PUSH_TO_S (raised-cosine edges), so |e| passes c_sig and the phase stops.
Run it from anywhere: ``python co_sim/examples/make_replay_example.py``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fmu_sources import dmp
from fmu_sources.cores.coupled_dmp import DmpSource, parse_reference_parameters

HERE = Path(__file__).resolve().parent
DEMO, RECORDING = HERE / "replay-demo.csv", HERE / "replay-recording.csv"
START, END, ARC_M, DEMO_S, DEMO_SAMPLES = (0.0, -0.2, -0.2), (0.4, 0.2, 0.2), 0.08, 4.0, 401
STEP_S, DURATION_S = 4e-3, 7.0
LAG_S, PUSH_M, PUSH_FROM_S, PUSH_TO_S, EDGE_S = 0.03, 0.2, 1.5, 3.0, 0.3


def demonstration() -> dmp.Demonstration:
    """Minimum jerk from START to END plus ARC_M sin(pi t / T) in z, sampled at DEMO_SAMPLES points."""
    base = dmp.minimum_jerk(START, END, DEMO_S, samples=DEMO_SAMPLES)
    y = base.y.copy()
    y[:, 2] += ARC_M * np.sin(np.pi * base.t / DEMO_S)
    return dmp.from_arrays(base.t, y)


def push(t: float) -> float:
    """0 outside [PUSH_FROM_S, PUSH_TO_S], PUSH_M inside, raised-cosine edges of EDGE_S."""
    rise = np.clip((t - PUSH_FROM_S) / EDGE_S, 0.0, 1.0)
    fall = np.clip((PUSH_TO_S - t) / EDGE_S, 0.0, 1.0)
    return PUSH_M * 0.5 * (1.0 - np.cos(np.pi * min(rise, fall)))


class LagRobot:
    """p = q + push along x, q a first-order lag on y (exact for y held over a step)."""

    def __init__(self, start: np.ndarray, step: float) -> None:
        self.q = np.array(start, dtype=float)
        self.y = self.q.copy()
        self.gain = 1.0 - np.exp(-step / LAG_S)
        self.p = np.zeros(3)

    def __call__(self, t: float, ref: dmp.CoupledDmp) -> np.ndarray:
        self.q += self.gain * (self.y - self.q)  # q(t) from q and y of the previous sample
        self.y[:] = ref.y
        self.p[:] = self.q
        self.p[0] += push(t)
        return self.p


def coupled_dmp(demo_file: Path, start: np.ndarray) -> dmp.CoupledDmp:
    """The CoupledDmp the FMU builds from ``demo_file`` with its defaults (its own DmpSource), started at ``start``."""
    cfg = parse_reference_parameters({"demo_file": str(demo_file)})
    model = DmpSource(cfg).model(start)
    return dmp.CoupledDmp(model, a_sig=cfg.a_sig, c_sig=cfg.c_sig, coupling=cfg.coupling, integrator=cfg.integrator)


def main() -> None:
    demo = demonstration()
    dmp.to_csv(demo, DEMO)
    start = np.asarray(START, dtype=float)
    run = dmp.rollout(coupled_dmp(DEMO, start), DURATION_S, STEP_S, robot=LagRobot(start, STEP_S))
    data = np.column_stack([run.t, run.p, run.y, run.phase])
    header = "# closed-loop rollout of fmu_sources.dmp written by make_replay_example.py\nt,p1,p2,p3,y1,y2,y3,s"
    np.savetxt(RECORDING, data, delimiter=",", header=header, comments="", fmt="%.12g")
    print(f"written: {DEMO}, {RECORDING} ({run.t.size} rows, max tau_a {run.tau_a.max():.3g} s)")


if __name__ == "__main__":
    main()
