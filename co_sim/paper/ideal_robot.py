"""A robot that realises the target impedance (paper eq. 10) exactly, stepped in-process.

    Lambda_d (p_ddot - y_ddot) + D_d (p_dot - y_dot) + K_d (p - y) = F_e(t) + F_ext     (10)

It is the closed loop of the inverse-dynamics impedance law on a perfectly known robot, the
"3-dof manipulator in operational space" of the paper's Sec. IV, without any FMU. The
reference (y, y_dot, y_ddot) is sampled at the start of each step and held (the same
sampled-data convention as the FMUs); the robot state is integrated by RK4.
"""

from __future__ import annotations

import numpy as np

from fmu_sources.interface import checks


class TargetImpedanceRobot:
    """p, p_dot of eq. (10) with diagonal Lambda_d, D_d, K_d (3 entries each)."""

    def __init__(self, p0, lambda_d=(1.0, 1.0, 1.0), d_d=(20.0, 20.0, 20.0), k_d=(100.0, 100.0, 100.0)):
        self.p = checks.finite_vector("p0", p0).copy()
        self.v = np.zeros(3)
        self.inv_lambda = 1.0 / np.array([checks.positive("Lambda_d", x) for x in lambda_d])
        self.d_d = np.array([checks.non_negative("D_d", x) for x in d_d])
        self.k_d = np.array([checks.non_negative("K_d", x) for x in k_d])

    def _acc(self, p, v, y, y_dot, y_ddot, force):
        return y_ddot + self.inv_lambda * (force - self.d_d * (v - y_dot) - self.k_d * (p - y))

    def step(self, dt: float, y, y_dot, y_ddot, force) -> None:
        """Advance by ``dt`` with the reference extrapolated from its sample, force held."""

        def deriv(tau, p, v):
            ref = y + y_dot * tau + 0.5 * y_ddot * tau * tau
            ref_dot = y_dot + y_ddot * tau
            return v, self._acc(p, v, ref, ref_dot, y_ddot, force)

        p, v = self.p, self.v
        k1p, k1v = deriv(0.0, p, v)
        k2p, k2v = deriv(0.5 * dt, p + 0.5 * dt * k1p, v + 0.5 * dt * k1v)
        k3p, k3v = deriv(0.5 * dt, p + 0.5 * dt * k2p, v + 0.5 * dt * k2v)
        k4p, k4v = deriv(dt, p + dt * k3p, v + dt * k3v)
        self.p = p + dt / 6.0 * (k1p + 2 * k2p + 2 * k3p + k4p)
        self.v = v + dt / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
