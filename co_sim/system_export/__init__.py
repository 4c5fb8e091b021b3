"""Exporting a co-simulated system: an SSP package of its FMUs and connections, or one system FMU."""
