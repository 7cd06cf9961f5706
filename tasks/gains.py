"""Stiffness and damping matrices from YAML: a scalar, a diagonal list, or a full matrix."""

from __future__ import annotations

import math
from typing import Annotated, Any

import numpy as np
from pydantic import PlainValidator, WithJsonSchema

from hqp.core.errors import TaskError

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


#: the shapes a gain may have, for the scenario file's JSON Schema (``hqp schema``); the
#: symmetry and definiteness of a matrix only the loader checks
_GAIN_JSON_SCHEMA = {
    "description": _EXPECTED,
    "anyOf": [
        {"type": "number", "minimum": 0},
        {"type": "array", "items": {"type": "number", "minimum": 0}, "minItems": 1},
        {
            "type": "array",
            "items": {"type": "array", "items": {"type": "number"}, "minItems": 1},
            "minItems": 1,
        },
    ],
}
GainSpec = Annotated[Any, PlainValidator(_parse_gain), WithJsonSchema(_GAIN_JSON_SCHEMA)]
"""A gain as written in YAML: ``700`` (times I), ``[700, 700, 700]`` (diagonal), or a matrix."""


def gain_matrix(value: float | list, m: int, what: str) -> np.ndarray:
    """The (m, m) matrix of a validated ``GainSpec`` (a scalar times the identity, a diagonal,
    or the matrix); raises ``TaskError`` if its size is not m (``gain_size_problem`` reports
    that as a configuration problem before a task is built)."""
    if isinstance(value, (int, float)):
        return float(value) * np.eye(m)
    problems = gain_size_problem(what, value, m)
    if problems:
        raise TaskError(f"{problems[0][0]}: {problems[0][1]}")
    arr = np.asarray(value, dtype=float)
    return np.diag(arr) if arr.ndim == 1 else arr


def gain_size_problem(key: str, value: float | list, m: int) -> list[tuple[str, str]]:
    """[(key, message)] if a validated gain is not a scalar, m diagonal values or m x m."""
    if isinstance(value, (int, float)):
        return []
    arr = np.asarray(value, dtype=float)
    if arr.shape in ((m,), (m, m)):
        return []
    return [(key, f"expected a scalar, {m} diagonal values or a {m}x{m} matrix, got {_shape(arr)}")]


def _shape(arr: np.ndarray) -> str:
    return f"{arr.shape[0]} entries" if arr.ndim == 1 else f"a {arr.shape[0]}x{arr.shape[1]} matrix"
