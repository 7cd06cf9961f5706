"""What a control tick accepts: the input contract both backends check, once, before anything
reaches numpy arithmetic or the compiled tick (``Controller.compute`` calls ``tick_inputs``).

- ``t`` [s]: a real number (``int``, ``float`` or a NumPy integer or floating scalar; not a
  bool, a complex number, a string or an array), finite. It may be negative and may go
  backwards: references are functions of t, nothing integrates it.
- ``q`` [rad], ``qdot`` [rad/s], ``tau_ext`` [N m]: n real numbers each, as a NumPy array or a
  sequence. A C-contiguous float64 array of shape (n,) is used as it is (the usual tick: no
  copy); other float and integer arrays are converted to float64 (ints are numbers too). Refused:
  bool arrays (a mask, not a measurement), complex numbers (even with a zero imaginary part:
  a measurement is real), strings, objects (``None``, dicts, ragged or mixed lists, ints too
  large for a float), any other shape (a scalar, (n, 1), (1, n), a list of the wrong length),
  and a masked array with a masked entry (a missing measurement; one with nothing masked is
  its data). ``tau_ext`` may be None; it is required where the controller compensates a
  measured external torque, and when it is given it must be finite.
- The values: q and qdot finite and within the joints' ranges (``controller.JointRanges``, run
  by the Python tick and mirrored by the compiled one); a refused tick computes nothing.

Every refusal is a ``StateError`` (a ``ControllerError``; ``MeasurementError`` for a value out
of range or not finite, naming the joint) whose message says what was wrong and what to pass;
no message formats a value it cannot (a huge float prints as ``1e+308``, a huge object by its
type and size).
"""

from __future__ import annotations

import math
import reprlib
from typing import Any

import numpy as np

from hqp.core.errors import StateError, TaskError

#: what each measured quantity is, for the messages
_UNITS = {"q": "joint positions [rad]", "qdot": "joint velocities [rad/s]",
          "tau_ext": "external joint torques [N m]"}  # fmt: skip
_FLOAT64 = np.dtype(np.float64)
#: dtype kinds converted to float64: floats, signed and unsigned integers
_REAL_KINDS = frozenset("fiu")
_KIND_NAMES = {"b": "bools", "c": "complex numbers", "O": "Python objects", "U": "strings",
               "S": "bytes", "V": "structured records", "M": "datetimes",
               "m": "timedeltas"}  # fmt: skip
_REPR = reprlib.Repr()
_REPR.maxstring = _REPR.maxother = 40
_REPR.maxlist = _REPR.maxtuple = _REPR.maxdict = _REPR.maxset = 4
_REPR.maxlong = 20


def brief(x: Any) -> str:
    """A short repr of ``x`` for a message: at most ~80 characters, and never an error."""
    try:
        if isinstance(x, np.ndarray):
            return f"{type(x).__name__} of dtype {x.dtype}, shape {x.shape}"
        return _REPR.repr(x)
    except Exception:  # (a repr that fails says nothing of the input: name its type)
        return f"a {type(x).__name__}"


def number(x: float, digits: int = 6) -> str:
    """``x`` for a message, however large: ``f"{x:.{digits}g}"`` (inf and nan as such)."""
    return f"{float(x):.{digits}g}"


def angle(x: float, decimals: int = 2, unit: str = "deg") -> str:
    """An angle [rad] (or rate [rad/s]) for a message in degrees (``unit``), or in radians
    where it is too large for degrees to mean anything."""
    if abs(x) < 1e9:
        return f"{math.degrees(x):.{decimals}f} {unit}"
    return f"{number(x)} {unit.replace('deg', 'rad')}"


def seconds(t: float) -> str:
    """The time of a tick for a message: ``1.2345 s`` (``.4f``), or ``1e+30 s``."""
    return f"{t:.4f} s" if abs(t) < 1e9 else f"{number(t)} s"


def as_time(t: Any) -> float:
    """t [s] as a finite float, or ``StateError``."""
    if type(t) is float and t - t == 0.0:  # the usual tick (x - x is nan for nan and ±inf)
        return t
    if isinstance(t, (bool, np.bool_)) or not isinstance(t, (int, float, np.integer, np.floating)):
        raise StateError(
            f"t must be a finite real number of seconds (int or float), got {brief(t)}"
        )
    try:
        value = float(t)
    except OverflowError:
        message = f"t must be a finite number of seconds, got an int beyond the floats ({brief(t)})"
        raise StateError(message) from None
    if not math.isfinite(value):
        raise StateError(f"t must be a finite number of seconds, got {number(value)}")
    return value


def as_measurement(x: Any, n: int, what: str, unit: str | None = None) -> np.ndarray:
    """``x`` as a C-contiguous float64 array of shape (n,), or ``StateError`` saying why not
    (the values are not checked: ``JointRanges`` or the compiled tick does that). ``what``
    names it in the message, ``unit`` says what it holds (default: by ``what``)."""
    if type(x) is np.ndarray and x.dtype is _FLOAT64 and x.shape == (n,) and x.flags.c_contiguous:
        return x  # the usual tick
    return _converted(x, n, what, unit or _UNITS.get(what, "numbers"))


def _converted(x: Any, n: int, what: str, unit: str) -> np.ndarray:
    """The slow path of ``as_measurement``: anything that is not already a float64 (n,)."""
    expected = f"{what} must be an array of {n} real numbers ({unit})"
    if isinstance(x, np.ma.MaskedArray):
        masked = np.ma.getmaskarray(x)
        if masked.any():
            raise StateError(
                f"{expected}: got a masked array with {int(masked.sum())} masked entries "
                "(missing measurements); the controller does not act without them"
            )
        x = np.ma.getdata(x)
    try:
        with np.errstate(all="ignore"):  # (a float128 beyond float64 becomes inf: refused later)
            a = np.asarray(x)
    except Exception as error:  # e.g. a ragged list; anything an __array__ raises
        raise StateError(
            f"{expected}: got {brief(x)}, which NumPy cannot read as an array ({brief(error)})"
        ) from None
    kind = a.dtype.kind
    if kind not in _REAL_KINDS:
        fix = {"c": "pass the real part if the imaginary part is zero",
               "b": "pass the numbers, not a mask"}.get(kind, "pass numbers")  # fmt: skip
        raise StateError(f"{expected}: got {_described(x, a)}; {fix}")
    if a.shape != (n,):
        raise StateError(f"{expected}: got shape {a.shape}; pass a flat array of {n}")
    with np.errstate(all="ignore"):
        return np.ascontiguousarray(a, dtype=np.float64)


def _described(x: Any, a: np.ndarray) -> str:
    """What ``x`` (read by NumPy as ``a``) is, for a message: "a dict ({'q': 1})", "a list
    of Python objects ([None, ...])", "an array of complex numbers (dtype complex128, ...)"."""
    kind = _KIND_NAMES.get(a.dtype.kind, f"dtype {a.dtype}")
    if isinstance(x, np.ndarray):
        return f"an array of {kind} (dtype {a.dtype}, shape {a.shape})"
    if x is None:
        return "None"
    name = type(x).__name__
    if a.ndim == 0:
        return f"a {name} ({brief(x)})"
    return f"a {name} of {kind} ({brief(x)})"


def tick_inputs(
    t: Any, q: Any, qdot: Any, tau_ext: Any, n: int, needs_tau_ext: bool
) -> tuple[float, np.ndarray, np.ndarray, np.ndarray | None]:
    """The tick's inputs as the backends take them (t a float; q, qdot and tau_ext float64
    (n,) arrays, tau_ext None where it is not given), or ``StateError``. ``needs_tau_ext``:
    the controller compensates a measured external torque, so tau_ext is required."""
    if (  # the usual tick, without a call: every check of the slow path below, inlined
        type(t) is float
        and t - t == 0.0  # (nan for nan and ±inf)
        and type(q) is np.ndarray
        and type(qdot) is np.ndarray
        and q.dtype is _FLOAT64
        and qdot.dtype is _FLOAT64
        and q.shape == qdot.shape == (n,)
        and q.flags.c_contiguous
        and qdot.flags.c_contiguous
        and tau_ext is None
        and not needs_tau_ext
    ):
        return t, q, qdot, None
    t = as_time(t)
    q = as_measurement(q, n, "q")
    qdot = as_measurement(qdot, n, "qdot")
    if tau_ext is not None:
        tau_ext = as_torque(tau_ext, n, "tau_ext")
    elif needs_tau_ext:
        raise StateError("this controller compensates a measured external torque: pass tau_ext")
    return t, q, qdot, tau_ext


def as_torque(x: Any, n: int, what: str) -> np.ndarray:
    """A measured joint torque ``what`` [N m] (``tau_ext``, ``tau_applied``): n finite real
    numbers as a float64 array (``as_measurement``), or ``StateError``."""
    x = as_measurement(x, n, what)
    if not math.isfinite(np.vdot(x, _zeros(n))):  # (x·0: nan for nan and ±inf, else 0)
        j = int(np.argmax(~np.isfinite(x)))
        raise StateError(f"{what} must be {n} finite values, got {number(x[j])} at index {j}")
    return x


def applied_input(tau_applied: Any, n: int, needs: bool) -> np.ndarray | None:
    """The torque the drives report having applied over the last period [N m], checked as a
    tick's other inputs (``as_torque``), or None where it is not given; ``needs``: the
    controller's momentum observer integrates it (``observer_torque: reported``), so it is
    required."""
    if tau_applied is not None:
        return as_torque(tau_applied, n, "tau_applied")
    if needs:
        raise StateError(
            "this controller's observer integrates the torque the drives report: pass "
            "tau_applied (the torque applied over the last period)"
        )
    return None


_ZEROS: dict[int, np.ndarray] = {}


def _zeros(n: int) -> np.ndarray:
    """A read-only (n,) zero vector, one per n (the finiteness tests' x·0)."""
    zeros = _ZEROS.get(n)
    if zeros is None:
        zeros = _ZEROS[n] = np.zeros(n)
        zeros.flags.writeable = False
    return zeros


def as_reference(x: Any, m: int, task: str, what: str, unit: str) -> np.ndarray:
    """An online reference's ``what`` (position, velocity, acceleration) of task ``task``: m
    finite real numbers as a new float64 array, or ``TaskError`` (as for ``as_measurement``)."""
    try:
        a = as_measurement(x, m, f"the {what}", unit)
    except StateError as error:
        raise TaskError(f"task {task!r}: {error}") from None
    if not math.isfinite(np.vdot(a, _zeros(m))):
        j = int(np.argmax(~np.isfinite(a)))
        raise TaskError(
            f"task {task!r}: the {what} must be {m} finite numbers, got {number(a[j])} at index {j}"
        )
    return a.copy()  # (the task keeps it: not the caller's array)
