"""The sources bundled into the FMUs, one folder per layer (docs/architecture.md), each importing only
from those below it:

1. ``compiled``: the numba kernels of the hot paths and eq. 8's phase stop;
2. ``interface``: ``declarations`` (the variables a core declares, and the core protocol), ``units``
   (the SI units of the modelDescriptions), ``checks`` (the argument checks) and ``catalogue`` (data
   only: the robots and the FMUs, their skin and core classes);
3. ``dmp`` (the DMP library) and, beside this package, ``plant`` (the arm: Pinocchio rigid-body
   dynamics, friction, integrator, robot loading);
4. ``cores``: the FMUs' cores (``coupled_dmp``, ``controller``, ``impedance``, ``goal_step``,
   ``disturbance``): pure numpy (Pinocchio for the robots), never pythonfmu or fmpy;
5. ``skins``: the thin pythonfmu slave classes over the cores, the only modules here importing
   pythonfmu.

``native`` holds the C of the standalone flavour. ``co_sim`` sits on top: building the FMUs,
running and exporting a system, sweeping, reproducing the paper, benchmarks, and the CLI.
"""
