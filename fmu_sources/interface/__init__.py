"""The bottom layer: declarations, units, argument checks and the catalogue (data only)."""
