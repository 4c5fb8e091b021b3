"""The quick, FMI-free demonstration: the coupled DMP against the paper's bounded disturbance.

Learns the paper's synthetic minimum-jerk demonstration (Sec. IV), then drives the ideal
target-impedance robot (eq. 10, ``co_sim.paper.ideal_robot``) with the proposed virtual reference
(eq. 9) and with the conventional one (y_d of eq. 8) under F_e = F0 + A sin(w t) (Fig. 2).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from co_sim.paper.ideal_robot import TargetImpedanceRobot
from fmu_sources import dmp

P0 = np.array([0.0, -0.2, -0.2])
GOAL = np.array([0.4, 0.2, 0.2])
F0 = np.array([0.4, 0.4, 1.0])
AMPLITUDE = np.array([0.2, 0.2, 0.8])
OMEGA = 0.785


@dataclass(frozen=True)
class DemoRun:
    """One closed-loop run: time and the signals of the paper's Figs. 3-5."""

    t: np.ndarray
    p: np.ndarray
    y: np.ndarray
    y_d: np.ndarray
    force: np.ndarray

    @property
    def tracking_error(self) -> np.ndarray:
        """|e_t| = |p - y_d| per sample (Fig. 4)."""
        return np.linalg.norm(self.p - self.y_d, axis=1)


def bounded_force(t: float) -> np.ndarray:
    """F_e(t) = F0 + A sin(w t) (paper Fig. 2)."""
    return F0 + AMPLITUDE * np.sin(OMEGA * t)


def run_closed_loop(
    model: dmp.DmpModel,
    coupling: bool,
    duration: float = 10.0,
    dt: float = 1e-3,
    force=bounded_force,
    k_d: float = 100.0,
    a_sig: float = 300.0,
    c_sig: float = 0.13,
) -> DemoRun:
    """Coupled DMP + ideal impedance robot (Lambda_d = I, D_d = 2 sqrt(K_d)) for ``duration``."""
    ref = dmp.CoupledDmp(model, a_sig=a_sig, c_sig=c_sig, coupling=coupling)
    robot = TargetImpedanceRobot(model.start, d_d=[2 * np.sqrt(k_d)] * 3, k_d=[k_d] * 3)
    n = int(round(duration / dt))
    t = np.arange(n + 1) * dt
    rec = {name: np.zeros((n + 1, 3)) for name in ("p", "y", "y_d", "force")}
    for i in range(n + 1):
        ref.evaluate(robot.p)
        f = force(t[i])
        rec["p"][i], rec["y"][i], rec["y_d"][i], rec["force"][i] = robot.p, ref.y, ref.y_d, f
        if i < n:
            y, y_dot, y_ddot = ref.y.copy(), ref.y_dot.copy(), ref.y_ddot.copy()
            ref.step(robot.p, dt)
            robot.step(dt, y, y_dot, y_ddot, f)
    return DemoRun(t=t, **rec)


def run_demo(out_dir: str | Path = "results/demo") -> dict:
    """Learn, run both schemes, write ``demo.png`` and return the headline numbers."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    model = dmp.learn(dmp.minimum_jerk(P0, GOAL, duration=4.0, samples=4001), n_kernels=30)
    runs = {name: run_closed_loop(model, coupling) for name, coupling in (("proposed", True), ("conventional", False))}
    metrics = {
        name: {
            "final_tracking_error_m": float(r.tracking_error[-1]),
            "max_tracking_error_after_2s_m": float(r.tracking_error[r.t > 2.0].max()),
        }
        for name, r in runs.items()
    }
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for name, r in runs.items():
        axes[0].plot(r.t, r.p[:, 2], label=f"p_z {name}")
        axes[1].semilogy(r.t, np.maximum(r.tracking_error, 1e-9), label=name)
    axes[0].plot(runs["proposed"].t, runs["proposed"].y_d[:, 2], "k--", label="y_d,z desired")
    axes[0].set(xlabel="t [s]", ylabel="z [m]", title="Position under the bounded disturbance (Fig. 3)")
    axes[1].set(xlabel="t [s]", ylabel="|p - y_d| [m]", title="Tracking error norm (Fig. 4)")
    for ax in axes:
        ax.grid(True)
        ax.legend()
    fig.tight_layout()
    fig.savefig(out_dir / "demo.png", dpi=120)
    plt.close(fig)
    return {"plot": str(out_dir / "demo.png"), **metrics}
