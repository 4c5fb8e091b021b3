"""The DMP library: learn from a demonstration, step online, stop the phase, couple.

Pure numpy, no FMI. Typical use::

    from fmu_sources import dmp
    demo = dmp.minimum_jerk([0, -0.2, -0.2], [0.4, 0.2, 0.2], duration=4.0)
    model = dmp.learn(demo, n_kernels=30)
    ref = dmp.CoupledDmp(model, a_sig=300, c_sig=0.13, coupling=True)
    ref.evaluate(p); tau = controller(ref.y, ref.y_dot, ref.y_ddot); ref.step(p, 1e-3)
"""

from fmu_sources.dmp.canonical import ExponentialPhase, LinearClock, make_canonical
from fmu_sources.dmp.coupled import CoupledDmp
from fmu_sources.dmp.demonstration import Demonstration, from_arrays, from_csv, minimum_jerk, to_csv
from fmu_sources.dmp.kernels import GaussianKernels
from fmu_sources.dmp.learning import learn
from fmu_sources.dmp.model import DmpModel
from fmu_sources.dmp.phase_stop import adaptive_tau
from fmu_sources.dmp.rollout import Rollout, rollout
from fmu_sources.dmp.storage import load, save

__all__ = [
    "CoupledDmp",
    "Demonstration",
    "DmpModel",
    "ExponentialPhase",
    "GaussianKernels",
    "LinearClock",
    "Rollout",
    "adaptive_tau",
    "from_arrays",
    "from_csv",
    "learn",
    "load",
    "make_canonical",
    "minimum_jerk",
    "rollout",
    "save",
    "to_csv",
]
