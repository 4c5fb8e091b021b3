"""Running a system: its description (system and scenario TOML), the fmpy master, the in-process runner,
results and metrics, ``dmp-cosim run`` and ``dmp-cosim replay``."""
