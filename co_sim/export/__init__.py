"""Building and exporting: the FMUs (pythonfmu's slave API on the project's own C FMI layer, ``fmi_layer/``),
their documentation and cross-check files, SSP packages and the system FMU."""
