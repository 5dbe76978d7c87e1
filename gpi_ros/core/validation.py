"""Input checks shared by the core: one helper per kind of check.

Each helper converts its input to a float array, checks it, and raises a
:class:`~gpi_ros.core.errors.ConfigError` subclass naming the field on failure.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from .errors import ConfigError, NotFiniteError, ShapeError


def as_vector(value: Any, name: str, size: int | None = None) -> np.ndarray:
    """Return ``value`` as a finite 1-D float array of length ``size`` (any if None)."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigError(name, f"expected a list of numbers, got {value!r}") from exc
    if arr.ndim == 0:
        arr = arr.reshape(1)
    if arr.ndim != 1:
        raise ShapeError(name, f"expected a vector, got an array of shape {arr.shape}")
    if size is not None and arr.shape[0] != size:
        raise ShapeError(name, f"expected {size} values, got {arr.shape[0]}")
    check_finite(arr, name)
    return arr


def as_matrix(value: Any, name: str, shape: tuple[int | None, int | None] | None = None) -> np.ndarray:
    """Return ``value`` as a finite 2-D float array of the given shape.

    A scalar is accepted for a 1x1 matrix and a flat list for a single row.
    ``None`` entries in ``shape`` accept any size along that axis.
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigError(name, f"expected a matrix (list of rows), got {value!r}") from exc
    if arr.ndim == 0:
        arr = arr.reshape(1, 1)
    elif arr.ndim == 1:
        arr = arr.reshape(1, -1)
    if arr.ndim != 2:
        raise ShapeError(name, f"expected a matrix, got an array of shape {arr.shape}")
    if shape is not None:
        rows, cols = shape
        if (rows is not None and arr.shape[0] != rows) or (cols is not None and arr.shape[1] != cols):
            want = f"({'any' if rows is None else rows}, {'any' if cols is None else cols})"
            raise ShapeError(name, f"expected shape {want}, got {arr.shape}")
    check_finite(arr, name)
    return arr


def check_finite(arr: np.ndarray, name: str) -> None:
    """Raise :class:`NotFiniteError` if ``arr`` has a NaN or an infinity."""
    if not np.all(np.isfinite(arr)):
        raise NotFiniteError(name, "contains NaN or infinity")


def check_symmetric(M: np.ndarray, name: str, rtol: float = 1e-9) -> None:
    """Raise :class:`ConfigError` unless ``M`` is square and symmetric."""
    if M.shape[0] != M.shape[1]:
        raise ShapeError(name, f"expected a square matrix, got shape {M.shape}")
    scale = max(1.0, float(np.max(np.abs(M))))
    if np.max(np.abs(M - M.T)) > rtol * scale:
        raise ConfigError(name, "expected a symmetric matrix")


def check_psd(M: np.ndarray, name: str) -> None:
    """Raise :class:`ConfigError` unless ``M`` is symmetric positive semi-definite."""
    check_symmetric(M, name)
    low = float(np.min(np.linalg.eigvalsh(M)))
    if low < -1e-12 * max(1.0, float(np.max(np.abs(M)))):
        raise ConfigError(name, f"expected a positive semi-definite matrix, smallest eigenvalue {low:.3g}")


def check_pd(M: np.ndarray, name: str) -> None:
    """Raise :class:`ConfigError` unless ``M`` is symmetric positive definite."""
    check_symmetric(M, name)
    low = float(np.min(np.linalg.eigvalsh(M)))
    if low <= 0.0:
        raise ConfigError(name, f"expected a positive definite matrix, smallest eigenvalue {low:.3g}")


def finite(value: Any, name: str) -> float:
    """Return ``value`` as a finite float (booleans are not numbers)."""
    if isinstance(value, (bool, np.bool_)):
        raise ConfigError(name, f"expected a number, got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError) as exc:
        raise ConfigError(name, f"expected a number, got {value!r}") from exc
    if not np.isfinite(x):
        raise NotFiniteError(name, f"expected a finite number, got {x}")
    return x


def positive(value: Any, name: str, *, allow_zero: bool = False) -> float:
    """Return ``value`` as a finite float that is > 0 (or >= 0 with ``allow_zero``)."""
    x = finite(value, name)
    if x < 0.0 or (x == 0.0 and not allow_zero):
        raise ConfigError(name, f"expected a number {'>=' if allow_zero else '>'} 0, got {x:g}")
    return x


def integer(value: Any, name: str, minimum: int | None = None) -> int:
    """Return ``value`` as an int, at least ``minimum`` when given."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) and not (
        isinstance(value, float) and value.is_integer()
    ):
        raise ConfigError(name, f"expected an integer, got {value!r}")
    i = int(value)
    if minimum is not None and i < minimum:
        raise ConfigError(name, f"expected an integer >= {minimum}, got {i}")
    return i


def choice(value: Any, name: str, options: Sequence[str]) -> str:
    """Return ``value`` if it is one of ``options``."""
    if value not in options:
        raise ConfigError(name, f"expected one of {', '.join(map(repr, options))}, got {value!r}")
    return str(value)
