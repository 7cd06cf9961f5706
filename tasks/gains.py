"""Stiffness and damping matrices from YAML: a scalar, a diagonal list, or a full matrix."""

from __future__ import annotations

import math
from typing import Annotated, Any

import numpy as np
from pydantic import PlainValidator, WithJsonSchema

_EXPECTED = (
    "expected a number >= 0 (times the identity), a list of diagonal values >= 0, "
    "or a symmetric positive semi-definite matrix (list of rows)"
)


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _parse_gain(value: Any) -> float | list:
    if _is_number(value):
        if not math.isfinite(value) or value < 0:
            raise ValueError(f"{_EXPECTED}; got {value!r}")
        return float(value)
    if isinstance(value, list) and value and all(_is_number(x) for x in value):
        if not all(math.isfinite(x) and x >= 0 for x in value):
            raise ValueError(f"{_EXPECTED}; got {value!r}")
        return [float(x) for x in value]
    if (
        isinstance(value, list)
        and value
        and all(isinstance(r, list) and all(_is_number(x) for x in r) for r in value)
    ):
        K = np.array(value, dtype=float) if len({len(r) for r in value}) == 1 else None
        if K is None or K.shape[0] != K.shape[1] or not np.all(np.isfinite(K)):
            raise ValueError(f"{_EXPECTED}; the matrix is not square and finite")
        if not np.allclose(K, K.T, atol=1e-12) or np.linalg.eigvalsh(K).min() < -1e-12:
            raise ValueError(f"{_EXPECTED}; the matrix is not symmetric positive semi-definite")
        return K.tolist()
    raise ValueError(f"{_EXPECTED}; got {value!r}")


GainSpec = Annotated[Any, PlainValidator(_parse_gain), WithJsonSchema({"description": _EXPECTED})]
"""A gain as written in YAML: ``700`` (times I), ``[700, 700, 700]`` (diagonal), or a matrix."""


def gain_matrix(value: float | list, m: int, what: str) -> np.ndarray:
    """The (m, m) matrix of a validated gain; raises ValueError if its size is not m."""
    if isinstance(value, (int, float)):
        return float(value) * np.eye(m)
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 1:
        if arr.shape != (m,):
            raise ValueError(f"{what}: expected {m} diagonal values, got {arr.shape[0]}")
        return np.diag(arr)
    if arr.shape != (m, m):
        raise ValueError(f"{what}: expected a {m}x{m} matrix, got {arr.shape[0]}x{arr.shape[1]}")
    return arr
