"""Identified joint friction of a real Franka Emika Panda, in the arm's friction model.

Gaz, Cognetti, Oliva, Robuffo Giordano & De Luca, "Dynamic identification of the Franka Emika
Panda robot with retrieval of feasible parameters using penalty-based optimization", IEEE RA-L
4(4), 2019, identify per joint i

    tau_f,i = phi1_i / (1 + exp(-phi2_i (qd_i + phi3_i))) - phi1_i / (1 + exp(-phi2_i phi3_i)),

a smooth Coulomb-like friction. With the offset phi3 (|phi3| <= 0.046 rad/s) left out, it is

    phi1 / (1 + exp(-phi2 qd)) - phi1 / 2 = (phi1 / 2) tanh(phi2 qd / 2),

exactly the arm's tanh-smoothed Coulomb term f_c tanh(qd / v_s) (``plant.arm``) with
f_c = phi1 / 2 and v_s = 2 / phi2; its slope at rest, f_c / v_s = phi1 phi2 / 4, is the
viscous damping the joint adds to small motions.
"""

from __future__ import annotations

import numpy as np

#: phi1 (N.m) of joints 1..7, as published with Gaz et al.'s identified dynamic model
PANDA_PHI1 = (0.54615, 0.87224, 0.64068, 1.2794, 0.83904, 0.30301, 0.56489)
#: phi2 (s/rad) of joints 1..7
PANDA_PHI2 = (5.1181, 9.0657, 10.136, 5.5903, 8.3469, 17.133, 10.336)
#: phi3 (rad/s) of joints 1..7, left out (see the module docstring)
PANDA_PHI3 = (0.039533, 0.025882, -0.04607, 0.036194, 0.026226, -0.021047, 0.0035526)


def panda_friction() -> dict[str, np.ndarray]:
    """The Panda's identified friction as arm parameters: coulomb_friction phi1 / 2, coulomb_velocity 2 / phi2."""
    phi1, phi2 = np.array(PANDA_PHI1), np.array(PANDA_PHI2)
    return {"coulomb_friction": phi1 / 2.0, "coulomb_velocity": 2.0 / phi2}
