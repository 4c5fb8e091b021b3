"""The sources bundled into the FMUs: the bottom layer, the cores, the pythonfmu skins, the catalogue.

Layers, each importing only from those below it:

1. the bottom layer, shared by ``plant`` and the cores: ``declarations`` (the variables a core
   declares, and the core protocol), ``units`` (the SI units of the modelDescriptions) and
   ``checks`` (the argument checks). Beside it ``catalogue``, data only: the robots and the FMUs
   (model name, slave class, core class, robot, defaults), importing nothing of the project;
2. ``plant`` (the arm: Pinocchio rigid-body dynamics, friction, integrator, robot loading);
3. the cores: ``reference`` and ``dmp`` (the coupled DMP), ``impedance`` and ``controller``
   (which use ``plant``'s robot models), ``disturbance``; pure numpy (Pinocchio for the robots),
   never pythonfmu or fmpy;
4. ``slaves``: the thin pythonfmu skins over the cores, the only modules here importing pythonfmu;
5. ``co_sim`` on top: running a system, building and exporting the FMUs, sweeping, reproducing the
   paper, benchmarks, and the CLI.
"""
