"""Co-simulation of the coupled-DMP controller, arm and disturbance FMUs on fmpy, and the CLI."""
