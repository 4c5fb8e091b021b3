"""Argument checks shared by the cores: each raises a ValueError naming the argument and value.

Part of the bottom layer (with ``declarations`` and ``units``) that ``plant`` and the cores share;
the cores, the skins (``fmu_sources.skins``) and ``co_sim`` build on it (see ``fmu_sources``).
"""

from __future__ import annotations

import math

import numpy as np


def positive(name: str, value: float) -> float:
    """Return ``value`` as a float if it is finite and > 0, else raise ValueError."""
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return value


def non_negative(name: str, value: float) -> float:
    """Return ``value`` as a float if it is finite and >= 0, else raise ValueError."""
    value = float(value)
    if not (math.isfinite(value) and value >= 0.0):
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    return value


def finite(name: str, value: float) -> float:
    """Return ``value`` as a float if it is finite, else raise ValueError."""
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return value


def finite_vector(name: str, value, size: int | None = 3) -> np.ndarray:
    """Return ``value`` as a float array of the given size with finite entries, else raise."""
    arr = np.array(value, dtype=float).reshape(-1)
    if size is not None and arr.size != size:
        raise ValueError(f"{name} must have {size} entries, got {arr.size}: {arr.tolist()!r}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()!r}")
    return arr


def at_least(name: str, value: int, minimum: int) -> int:
    """Return ``value`` as an int if it is an integer >= ``minimum``, else raise ValueError."""
    if int(value) != value or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def in_range(name: str, value: int, minimum: int, maximum: int) -> int:
    """Return ``value`` as an int if it is an integer in [minimum, maximum], else raise ValueError."""
    if int(value) != value or not minimum <= value <= maximum:
        raise ValueError(f"{name} must be an integer from {minimum} to {maximum}, got {value!r}")
    return int(value)


def one_of(name: str, value: str, choices: tuple[str, ...]) -> str:
    """Return ``value`` if it is one of ``choices``, else raise ValueError."""
    if value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(choices)}; got {value!r}")
    return value


# ---- the one check of a declared variable's value (fmu_sources.interface.declarations.Variable) ---------------
_ARTICLE = {"Real": "a number", "Integer": "an integer", "Boolean": "true or false", "String": "a string"}


def _bound_text(decl) -> str:
    """' >= 0', ' > 0', ' from 2 to 1000', ' in [0, 1)' or '' for a Real/Integer declaration."""
    lo, hi = decl.min, decl.max
    if lo is not None and hi is not None:
        if decl.kind == "Integer":
            return f" from {lo:g} to {hi:g}"
        left = "(" if decl.min_exclusive else "["
        right = ")" if decl.max_exclusive else "]"
        return f" in {left}{lo:g}, {hi:g}{right}"
    if lo is not None:
        return f" {'>' if decl.min_exclusive else '>='} {lo:g}"
    if hi is not None:
        return f" {'<' if decl.max_exclusive else '<='} {hi:g}"
    return ""


def allowed(decl, element: bool = False) -> str:
    """What a declaration accepts, in words: 'a finite number > 0', '3 finite numbers >= 0 (...)'.

    ``element``: what one element of a vector accepts.
    """
    if decl.kind == "String":
        return f"one of {', '.join(decl.choices)}" if decl.choices else "a string"
    if decl.kind == "Boolean":
        return "true or false"
    if decl.size and not element:
        plural = "finite numbers" if decl.kind == "Real" else "integers"
        return f"{decl.size} {plural}{_bound_text(decl)} (a list of {decl.size}, or one number for every element)"
    kind = "a finite number" if decl.kind == "Real" else "an integer"
    return f"{kind}{_bound_text(decl)}"


def _refuse(decl, name: str, value, where: str) -> ValueError:
    prefix = f"{where}: " if where else ""
    return ValueError(f"{prefix}{name} must be {allowed(decl, element=name != decl.name)}, got {value!r}")


def _in_bounds(decl, x: float) -> bool:
    lo, hi = decl.min, decl.max
    if lo is not None and (x <= lo if decl.min_exclusive else x < lo):
        return False
    return not (hi is not None and (x >= hi if decl.max_exclusive else x > hi))


def _number(decl, name: str, value, where: str) -> float | int:
    """One Real (finite float) or Integer (integral: 3.0 is 3, 2.9 is refused) element, in bounds."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | float | np.integer | np.floating):
        raise _refuse(decl, name, value, where)
    x = float(value)
    if not math.isfinite(x) or not _in_bounds(decl, x):
        raise _refuse(decl, name, value, where)
    if decl.kind == "Integer":
        if x != int(x):
            raise _refuse(decl, name, value, where)
        return int(x)
    return x


def check_value(decl, value, where: str = ""):
    """``value`` checked against the declaration ``decl`` and coerced; ValueError otherwise.

    Boolean: a bool only (numpy's too). Integer: integral (3.0 gives 3, 2.9 is refused). Real: a
    finite number. String: a str, one of ``decl.choices`` when given. A vector (``decl.size`` > 0):
    a list of ``size`` numbers, or one number for every element (broadcast); returns a float array.
    Every element within min/max (exclusive where declared). The error names ``where`` (a file, --set,
    the FMU), the variable (the element of a vector), the value and what is allowed.
    """
    if decl.kind == "Boolean":
        if not isinstance(value, bool | np.bool_):
            raise _refuse(decl, decl.name, value, where)
        return bool(value)
    if decl.kind == "String":
        if not isinstance(value, str) or (decl.choices and value not in decl.choices):
            raise _refuse(decl, decl.name, value, where)
        return value
    if not decl.size:
        return _number(decl, decl.name, value, where)
    if isinstance(value, list | tuple | np.ndarray):
        items = list(np.asarray(value, dtype=object).reshape(-1)) if isinstance(value, np.ndarray) else list(value)
        if len(items) != decl.size:
            raise _refuse(decl, decl.name, value, where)
    else:
        _number(decl, decl.name, value, where)
        items = [value] * decl.size
    return np.array([_number(decl, f"{decl.name}[{i}]", x, where) for i, x in enumerate(items, 1)], dtype=float)


def checked_parameters(declarations, params, where: str = "") -> dict:
    """{name: checked value} of every parameter in ``declarations``: ``params``'s value, else the start.

    A name of ``params`` that is not a declared parameter is a ValueError naming it and the known ones.
    """
    declared = {d.name: d for d in declarations if d.causality == "parameter"}
    unknown = sorted(set(params) - set(declared))
    if unknown:
        prefix = f"{where}: " if where else ""
        name = unknown[0]
        raise ValueError(f"{prefix}unknown parameter {name!r} = {params[name]!r}; known: {', '.join(declared)}")
    out = {}
    for name, decl in declared.items():
        if name in params:
            out[name] = check_value(decl, params[name], where)
        else:
            start = decl.element_starts() if decl.size else decl.start
            out[name] = check_value(decl, start, where)
    return out
