"""Argument checks shared by the envs and their configuration objects: a NaN or a negative physical constant
must fail where it is given, naming itself, not as a strange episode later."""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def check_number(name: str, value: Any, low: float = -math.inf, high: float = math.inf, low_open: bool = False) -> float:
    """``value`` as a float if it is a finite number in ``[low, high]`` (``(low, high]`` with ``low_open``), else
    a ValueError naming ``name`` (see the module docstring).

    :param name: the argument's name, for the error message
    :param value: the value to check
    :param low: smallest allowed value
    :param high: largest allowed value
    :param low_open: exclude ``low`` itself
    """
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(number) or number > high or number < low or (low_open and number == low):
        bound = f"{'above' if low_open else 'at least'} {low:g}" if low > -math.inf else "finite"
        if high < math.inf:
            bound += f" and at most {high:g}"
        raise ValueError(f"{name} must be a finite number {bound}, got {value!r}")
    return number


def check_vector(name: str, value: Any, size: int, low: float = -math.inf) -> np.ndarray:
    """``value`` as a float array of ``size`` finite numbers, each at least ``low``, else a ValueError naming ``name``.

    :param name: the argument's name, for the error message
    :param value: the value to check
    :param size: the number of entries it must have
    :param low: smallest allowed entry
    """
    try:
        vector = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be {size} numbers, got {value!r}") from None
    if vector.shape != (size,) or not np.all(np.isfinite(vector)) or np.any(vector < low):
        kind = "finite numbers" if low == -math.inf else f"finite numbers of at least {low:g}"
        raise ValueError(f"{name} must be {size} {kind}, got {value!r}")
    return vector
