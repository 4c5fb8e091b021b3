"""The cores of the FMUs: the laws and their state, pure numpy (Pinocchio for the robots)."""
