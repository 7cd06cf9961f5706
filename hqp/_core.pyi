"""The compiled control tick (hqp.runtime.compiled is its Python side)."""

from collections.abc import Sequence
import enum
from typing import Annotated

import numpy
from numpy.typing import NDArray


def build_info() -> dict: ...

MAX_SIZE: int = 48

def dual_active_set(P: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='F')], c: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C')], A: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='F')], b: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C')], C: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='F')], l: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C')], u: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C')], lb: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C')], ub: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C')], rank: int, feasible: bool = False) -> tuple: ...

def row_basis(J_A: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='F')], L: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='F')], rank_tol: float) -> tuple: ...

def required_size(n: int, dims: Sequence[int], inequality: Sequence[bool], cascade: bool, saturation: bool = False) -> int: ...

class LevelStatus(enum.Enum):
    SOLVED = 0

    SATURATED = 1

    NOT_CONVERGED = 2

    INVALID_INPUT = 3

    SKIPPED = 4

class Note(enum.Enum):
    NONE = 0

    INVALID_TERM = 1

    NOT_CONVERGED = 2

    SATURATED = 3

    MISSED_BOUND = 4

    WIDENED = 5

    INVALID_DYNAMICS = 6

    INFEASIBLE = 7

class Leaf:
    pass

def line(start: Annotated[NDArray[numpy.float64], dict(shape=(3), order='C')], goal: Annotated[NDArray[numpy.float64], dict(shape=(3), order='C')], t_start: float, t_end: float) -> Leaf: ...

def circle(e1: Annotated[NDArray[numpy.float64], dict(shape=(3), order='C')], e2: Annotated[NDArray[numpy.float64], dict(shape=(3), order='C')], centre: Annotated[NDArray[numpy.float64], dict(shape=(3), order='C')], radius: float, phase: float, t_start: float, t_end: float, omega: float, ramp: float) -> Leaf: ...

class PointReference:
    def __init__(self) -> None: ...

    def add_part(self, arg0: float, arg1: Sequence[Leaf], /) -> None: ...

class Tick:
    def __init__(self, model: str, frames: Sequence[str], tool_length: float, trocar: Annotated[NDArray[numpy.float64], dict(shape=(3), order='C')] | None, lower: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C')], upper: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C')], gravity: bool, coriolis: bool, friction: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C')] | None, rank_tol: float) -> None: ...

    def add_rcm(self, arg0: str, arg1: bool, arg2: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='F')], arg3: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='F')], arg4: float, /) -> None: ...

    def add_cartesian_impedance(self, arg0: str, arg1: str, arg2: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='F')], arg3: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='F')], arg4: bool, arg5: PointReference, /) -> None: ...

    def add_joint_compliance(self, name: str, K: Annotated[NDArray[numpy.float64], dict(shape=(None, None), order='F')], d: float, q_fixed: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C')] | None, t_latch: float | None) -> None: ...

    def add_joint_limit_avoidance(self, arg0: str, arg1: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C')], arg2: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C')], arg3: float, arg4: float, arg5: float, arg6: float, /) -> None: ...

    def add_redundancy(self, arg0: str, arg1: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C')], arg2: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C')], arg3: float, arg4: float, arg5: float, arg6: float, arg7: float, arg8: float, arg9: float, /) -> None: ...

    def add_tool_roll(self, arg0: str, arg1: Annotated[NDArray[numpy.float64], dict(shape=(3), order='C')], arg2: float, arg3: float, arg4: float, /) -> None: ...

    def add_fixture(self, name: str, kind: str, frame: str = 'tool_tip', point: Annotated[NDArray[numpy.float64], dict(shape=(3), order='C')] = ..., normal: Annotated[NDArray[numpy.float64], dict(shape=(3), order='C')] = ..., centre: Annotated[NDArray[numpy.float64], dict(shape=(3), order='C')] = ..., radius: float = 0.0, tolerance: float = 0.0, eps: float = 1e-09, omega: float = 20.0, margin: float = 0.002, hysteresis: float = 0.001) -> None: ...

    def set_external(self, levels: int, gain: float, period: float, sensor: bool, reported: bool = False) -> None: ...

    def set_ranges(self, lo: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C')], hi: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C')], vmax: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C')], tau_ext_max: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C')] | None = None) -> None: ...

    def set_cascade(self, rank_tol: float, max_iter: int, eps_abs: float, task_weight: float | None, active_set: bool = False) -> None: ...

    def set_joint_limits(self, arg0: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C')], arg1: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C')], arg2: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C')], arg3: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C')], arg4: float, /) -> None: ...

    def set_saturation(self, saturation: bool) -> None: ...

    @property
    def output_size(self) -> int: ...

    @property
    def layout(self) -> list[tuple[str, int, int, int]]: ...

    def step(self, t: float, q: Annotated[NDArray[numpy.float64], dict(shape=(None,), writable=False)], v: Annotated[NDArray[numpy.float64], dict(shape=(None,), writable=False)], out: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu')], tau_ext: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu', writable=False)] | None = None, tau_applied: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C', device='cpu', writable=False)] | None = None) -> int: ...

    def time_compute(self, arg0: float, arg1: Annotated[NDArray[numpy.float64], dict(shape=(None,), writable=False)], arg2: Annotated[NDArray[numpy.float64], dict(shape=(None,), writable=False)], arg3: int, /) -> float: ...

    @property
    def stage_ns(self) -> Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C')]: ...

    def time_floor(self, arg0: Annotated[NDArray[numpy.float64], dict(shape=(None,), writable=False)], arg1: Annotated[NDArray[numpy.float64], dict(shape=(None,), writable=False)], arg2: int, /) -> float: ...

    @property
    def estimate(self) -> Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C')] | None: ...

    def reset(self) -> None: ...

    def set_reference(self, arg0: int, arg1: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C')], arg2: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C')], arg3: Annotated[NDArray[numpy.float64], dict(shape=(None,), order='C')], /) -> None: ...
