"""Compiled hot cores (numba): each kernel here has a plain reference implementation elsewhere in
the library, whose docstring gives the equation; tests/unit/test_compiled_*.py compare the two."""
