"""User-facing errors: bad input gets one line naming the cause and a non-zero exit, not a traceback."""
from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from numpy.typing import ArrayLike


class UserError(ValueError):
    """Invalid input from the user (parameter, config key, URL, file). The message names the cause."""


def require_finite(name: str, value: float | ArrayLike) -> None:
    """Raise UserError naming `name` unless every element of `value` is finite."""
    import numpy as np

    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise UserError(f"{name} must be finite, got {value!r}")


def require_positive(name: str, value: float) -> None:
    """Raise UserError naming `name` unless `value` is a finite number > 0."""
    require_finite(name, value)
    if not float(value) > 0.0:
        raise UserError(f"{name} must be > 0, got {value!r}")
