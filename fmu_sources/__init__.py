"""Cores bundled into the FMUs, and the thin pythonfmu skins over them.

The cores (``fmu_sources.dmp``, ``fmu_sources.control``, ``fmu_sources.disturbance``) are
pure numpy (plus Pinocchio for the robot models) and never import pythonfmu or fmpy.
Only ``fmu_sources.slaves`` does.
"""
