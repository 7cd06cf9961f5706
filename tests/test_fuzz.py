"""Garbage into both backends and both solvers (hypothesis): random sequences of ticks, online
references and resets, whose inputs (the reported torque ``tau_applied`` among them) are valid
or anything else (strings, dicts, None, complex,
bool, object and masked arrays, lists of the wrong length, 2-D arrays, int and float32 arrays,
huge and tiny values, NaN and ±inf in any slot, a non-finite, huge, negative or backwards t).

Each call either returns a finite torque within the limits or raises the project's own error
(``hqp.HqpError``), never another exception, and never a NumPy warning (they are errors here);
the two backends accept and refuse the same calls, with the same error, and agree on the torques
(within 1e-8 over a sequence; 1e-9 per state in tests/test_compiled.py, wherever both solve
every level); and an
input refused before the tick ran (``StateError``, ``TaskError``: the checks of
``hqp.model.inputs``) changes nothing: a twin controller that never saw it gives bit for bit the
same torques afterwards. A tick refused inside (a non-finite task term, a failed solve) is given to
the twin too: the tasks ran in both.

Deterministic and bounded, as tests/test_properties.py: ``derandomize=True``, no database, a
fixed number of examples. A crash of the compiled tick would end the pytest process: a failure.
"""

from __future__ import annotations

import copy
import functools
import math
import warnings

import numpy as np
import pytest
import yaml
from conftest import CONFIGS
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import hqp
from hqp.core.errors import HqpError, StateError, TaskError

SETTINGS = settings(
    max_examples=40,
    derandomize=True,
    database=None,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
#: relative, between the backends' τ_c: 1e-9 per state (tests/test_compiled.py), here after a
#: sequence of harsh states whose differences the momentum observer carries from tick to tick
TOLERANCE = 1e-8
#: fewer examples where the Python tick is slowest (~0.5 ms at q0; up to ms at harsh states)
EXAMPLES = {("fixture", "cascade_qp"): 20}
N = 7
SOLVERS = ["projector", "cascade_qp"]


def _sensor() -> dict:
    """paper_improved.yaml with the sensor estimate: the tick needs tau_ext."""
    data = yaml.safe_load((CONFIGS / "paper_improved.yaml").read_text())
    data["controller"]["external_torque"]["estimator"] = "sensor"
    return data


#: the scenarios: the paper's (a latched posture, a min-jerk reference), a virtual fixture with
#: the observer on the reported torque (which the tick then needs) and the joint limits (an
#: inequality level), the sensed external torque
SCENARIOS = {
    "paper": lambda: yaml.safe_load((CONFIGS / "paper.yaml").read_text()),
    "fixture": lambda: yaml.safe_load((CONFIGS / "virtual_fixture.yaml").read_text()),
    "sensor": _sensor,
}


@functools.cache
def _scenario(name: str, solver: str = "projector") -> hqp.Scenario:
    data = copy.deepcopy(SCENARIOS[name]())
    data["controller"]["solver"] = solver
    return hqp.parse_scenario(data, f"{name}.yaml")


@functools.cache
def rig(scenario: str, solver: str) -> dict[str, hqp.Controller]:
    """Per backend, the controller that sees the garbage and its twin that sees only what the
    first accepted."""
    parsed = _scenario(scenario, solver)
    robot = hqp.build_robot(parsed.robot)
    out = {}
    for backend in ("python", "compiled"):
        for role in ("fuzzed", "twin"):
            c = hqp.build_controller(parsed, robot=robot, backend=backend)
            assert c.backend == backend
            out[f"{backend} {role}"] = c
    return out


# -- what the calls are made of -------------------------------------------------------------
def _ranges():
    """(lo, hi, vmax): the bounds of the measurements the controller accepts (the same
    arithmetic as ``JointRanges``'), and the joints' own limits (lower, upper)."""
    r = rig("paper", "projector")["python fuzzed"].ranges
    assert r is not None
    lo, hi = r.q_lower - r.q_tolerance, r.q_upper + r.q_tolerance
    return lo, hi, r.velocity_factor * r.velocity, r.q_lower, r.q_upper


LO, HI, VMAX, Q_LOWER, Q_UPPER = _ranges()
SPECIAL = [math.nan, math.inf, -math.inf, 1e308, -1e308, 1e300, 1e20, -1e20, 5e-324, 1e-300, -0.0]


@st.composite
def _measurement(draw, low, high, edges):
    """Within [low, high] per joint; one time in eight one joint at or just past what the
    controller accepts (``edges``: per joint, the values to pick from)."""
    fractions = draw(st.lists(st.floats(0.0, 1.0), min_size=N, max_size=N))
    x = low + np.asarray(fractions) * (high - low)
    if draw(st.integers(0, 7)) == 0:
        j = draw(st.integers(0, N - 1))
        x[j] = draw(st.sampled_from(edges[j]))
    return x


def _edges(lo, hi):
    return [[lo[j], hi[j], np.nextafter(lo[j], -np.inf), np.nextafter(hi[j], np.inf)]
            for j in range(N)]  # fmt: skip


valid_q = _measurement(Q_LOWER, Q_UPPER, _edges(LO, HI))
valid_qdot = _measurement(-0.25 * VMAX, 0.25 * VMAX, _edges(-VMAX, VMAX))


def _array(entries):
    return st.tuples(*entries).map(lambda xs: np.array(xs, dtype=float))


valid_tau_ext = _array([st.floats(-20.0, 20.0)] * N)
#: [N m] a torque the drives report: within the smallest joint's torque limit (A6, A7: 40 N m)
valid_tau_applied = _array([st.floats(-40.0, 40.0)] * N)
valid_point = _array([st.floats(-0.1, 0.1), st.floats(0.45, 0.6), st.floats(0.0, 0.15)])


def _put(a: np.ndarray, j: int, x: float) -> np.ndarray:
    b = a.copy()
    b[j % b.size] = x
    return b


def _masked(a: np.ndarray, j: int) -> np.ndarray:
    mask = np.zeros(a.shape, bool)
    mask[j % a.size] = True
    return np.ma.masked_array(a, mask=mask)


def _long_double(a: np.ndarray) -> np.ndarray:
    b = a.astype(np.longdouble)
    b[0] = np.longdouble(1e300) ** 2  # beyond float64 where long double is wider: inf
    return b


#: things that are no array of numbers at all
with warnings.catch_warnings():  # (np.matrix's PendingDeprecationWarning)
    warnings.simplefilter("ignore")
    OBJECTS = [
        None, "q", "", b"1234567", {"q": 1.0}, {}, set(), 1j, True, 0.5, 3, object(), [], [[]],
        [None] * N, [[0.0] * 3, [0.0] * 4], [10**400] * N, ["0.1"] * N, [1j] * N,
        np.full(N, np.nan), np.full(N, np.inf), np.zeros(N, bool), np.zeros(N, "datetime64[s]"),
        np.zeros(N, [("a", float)]), np.zeros((N, N)), np.zeros(0), np.float64(0.1),
        np.matrix(np.zeros(N)),
    ]  # fmt: skip


def weighted(*pairs):
    """One of the strategies, drawn with the given weights: ``weighted((3, a), (1, b))``."""
    return st.sampled_from([s for w, s in pairs for _ in range(w)]).flatmap(lambda s: s)


#: what a valid (n,) float64 array becomes: accepted (converted) or refused, by its type
CHANGES = {
    "list": lambda a: a.tolist(),
    "tuple": lambda a: tuple(a),
    "float32": lambda a: a.astype(np.float32),
    "float16": lambda a: a.astype(np.float16),
    "big-endian": lambda a: a.astype(">f8"),
    "long double beyond float64": _long_double,
    "not contiguous": lambda a: np.repeat(a, 2)[::2],
    "negative stride": lambda a: a[::-1].copy()[::-1],
    "not aligned": lambda a: _unaligned(a),
    "int64": lambda a: np.round(a).astype(np.int64),
    "uint8": lambda a: np.round(np.abs(a)).astype(np.uint8),
    "list of ints": lambda a: np.round(a).astype(int).tolist(),
    "nothing masked": lambda a: np.ma.masked_array(a),
    "bool": lambda a: a.astype(bool),
    "complex, zero imaginary": lambda a: a.astype(complex),
    "complex": lambda a: a + 1e-3j,
    "object": lambda a: a.astype(object),
    "str": lambda a: a.astype(str),
    "column": lambda a: a.reshape(-1, 1),
    "row": lambda a: a.reshape(1, -1),
    "two rows": lambda a: np.stack([a, a]),
    "one short": lambda a: a[:-1],
    "one more": lambda a: np.append(a, 0.0),
    "list, one more": lambda a: [*a.tolist(), 0.0],
    "scalar": lambda a: a[0],
    "all NaN": lambda a: np.full_like(a, np.nan),
}


def _unaligned(a: np.ndarray) -> np.ndarray:
    buffer = np.zeros(a.size * 8 + 1, np.uint8)
    b = np.ndarray(a.shape, np.float64, buffer=buffer.data, offset=1)
    b[:] = a
    return b


def garbage(valid, n: int):
    """A vector of n: valid (one time in five), else one kind of garbage, each kind as likely:
    valid with a changed type or shape (``CHANGES``), with NaN, ±inf, a huge or tiny value in
    one slot, with a masked slot; lists of any floats, ints or mixed things; no array at all."""
    entry = st.one_of(st.none(), st.text(max_size=2), st.floats(), st.complex_numbers())
    kinds = [
        valid,
        st.tuples(valid, st.integers(0, n - 1), st.sampled_from(SPECIAL)).map(lambda x: _put(*x)),
        st.tuples(valid, st.integers(0, n - 1), st.floats()).map(lambda x: _put(*x)),
        st.tuples(valid, st.integers(0, n - 1)).map(lambda x: _masked(*x)),
        *(valid.map(change) for change in CHANGES.values()),
        st.lists(st.floats(), max_size=2 * n),
        st.lists(st.floats(), min_size=n, max_size=n),
        st.lists(st.integers(), min_size=n, max_size=n),  # Python ints, beyond float too
        st.lists(entry, min_size=n, max_size=n),
        st.sampled_from(OBJECTS),
        st.text(max_size=4),
        st.complex_numbers(),
        st.dictionaries(st.text(max_size=2), st.floats(), max_size=2),
    ]
    return weighted((len(kinds) // 4, valid), *((1, kind) for kind in kinds))


ACCEPTED_TIMES = [
    np.float64(1.5), np.float32(2.5), np.float16(0.5), np.int64(3), np.longdouble(1.0),
    np.uint8(1), 2**1000,
]  # fmt: skip
REFUSED_TIMES = [
    True, np.bool_(False), 1j, 1 + 0j, "1.0", None, b"1", [1.0], (1.0,), np.array(1.0),
    np.array([1.0]), {"t": 1.0}, np.float32("nan"), np.longdouble("inf"),
]  # fmt: skip
#: times the tick accepts: in the run, negative, huge, ints and NumPy scalars
accepted_times = st.one_of(
    st.floats(0.0, 6.0),
    st.floats(0.0, 6.0),
    st.floats(0.0, 6.0),
    st.floats(-10.0, 0.0),  # negative (references hold their start)
    st.floats(-1e300, 1e300),  # anything finite, tiny and huge too
    st.integers(-3, 10),
    st.sampled_from(ACCEPTED_TIMES),
)
#: and what it refuses
refused_times = st.one_of(
    st.sampled_from([math.nan, math.inf, -math.inf, np.float32("nan"), 10**400, -(10**400)]),
    st.sampled_from(REFUSED_TIMES),
    st.text(max_size=3),
    st.complex_numbers(),
)


@st.composite
def compute(draw, garbage_rate: int = 2):
    """("compute", t, q, qdot, tau_ext, tau_applied): valid, or with one slot garbage, or all
    of them (a valid tau_applied is a torque: a tick of the fixture's observer needs one, the
    others ignore it; None is among the garbage)."""
    slots = {
        "t": (accepted_times, st.one_of(refused_times, accepted_times)),
        "q": (valid_q, garbage(valid_q, N)),
        "qdot": (valid_qdot, garbage(valid_qdot, N)),
        "tau_ext": (weighted((1, st.none()), (1, valid_tau_ext)), garbage(valid_tau_ext, N)),
        "tau_applied": (valid_tau_applied, garbage(valid_tau_applied, N)),
    }
    choices = [None] * garbage_rate + [*slots, "all"]
    bad = draw(st.sampled_from(choices)) if garbage_rate else None
    return (
        "compute",
        *(draw(bad_ if bad in (name, "all") else good) for name, (good, bad_) in slots.items()),
    )


#: positions [m] (used as velocities and accelerations too): reachable, garbage, or huge
reference_part = weighted(
    (4, valid_point),
    (2, garbage(valid_point, 3)),
    (1, st.sampled_from([[1e300, 0.0, 0.0], [0.0, 1e308, 0.0], [-1e308, 1e308, 1e308], [1e6] * 3])),
)
#: names of no task with a settable reference, or no name at all
NAMES = ["rcm", "posture", "tissue", "nope", "", None, 0, 1j, b"tool_tip", ("tool_tip",),
         np.array(["tool_tip"]), np.array("tool_tip")]  # fmt: skip
set_reference = st.tuples(
    st.just("set_reference"),
    weighted((6, st.just("tool_tip")), (2, st.sampled_from(NAMES))),
    reference_part,
    weighted((2, st.none()), (1, reference_part)),
    weighted((2, st.none()), (1, reference_part)),
)
reset = st.just(("reset",))


@st.composite
def programs(draw):
    """A sequence of calls, the last a valid tick (what the garbage before it left behind):
    mostly ticks, some online references, a reset now and then."""
    kinds = st.sampled_from(["compute"] * 6 + ["set_reference"] * 2 + ["reset"])
    ops = {"compute": compute(), "set_reference": set_reference, "reset": reset}
    program = [draw(ops[draw(kinds)]) for _ in range(draw(st.integers(2, 10)))]
    return [*program, draw(compute(garbage_rate=0))]


# -- running them ---------------------------------------------------------------------------
def call(controller: hqp.Controller, op: tuple):
    """("ok", output or None) or ("refused", the HqpError); anything else propagates."""
    try:
        if op[0] == "compute":
            out = controller.compute(*op[1:])
            assert isinstance(out.tau_c, np.ndarray) and out.tau_c.shape == (N,)
            assert out.tau_c.dtype == np.float64 and np.all(np.isfinite(out.tau_c)), out.tau_c
            limits = controller.limits
            assert np.all(limits.lower <= out.tau_c) and np.all(out.tau_c <= limits.upper)
            return "ok", out
        if op[0] == "set_reference":
            controller.set_reference(op[1], op[2], op[3], op[4])
            return "ok", None
        controller.reset()
        return "ok", None
    except HqpError as error:
        return "refused", error


def _relative(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b), initial=0.0) / max(1.0, np.max(np.abs(a), initial=0.0)))


#: [N, N m] a task force, or a torque before the clip, above this (a reference 1e300 m away, a
#: sensed torque of 1e20 N m) leaves the backends' τ_c uncompared: each is finite and within
#: the limits, but a QP whose gradient is 1e303 is solved to nothing like 1e-9 by either, and
#: τ + ĥ of 1e19 N m is clipped from a sum whose rounding is 1e3 N m
SCALE_COMPARED = 1e12


def comparable(out) -> bool:
    """Whether both backends' torques should agree within TOLERANCE: every level solved (as in
    tests/test_compiled.py: at harsh states, 0-4 in 1,000 leave a level unsolved in the one
    backend or the other) and forces and torques of a physical size. After a tick that is not,
    the two histories differ (the observer reads the last τ_c; the warm starts), until a reset."""
    scale = max(float(np.max(np.abs(x))) for x in [out.tau, out.h, *(t.F for t in out.terms)])
    return out.solution.solved and scale <= SCALE_COMPARED


# -- the contract (README, hqp/model/inputs.py), written again independently
# ------------------------
def not_real_numbers(x, n: int) -> bool:
    """Whether ``x`` is no (n,) array of real numbers: what the tick refuses by its type."""
    if isinstance(x, np.ma.MaskedArray) and np.ma.getmaskarray(x).any():
        return True
    try:
        a = np.asarray(x)
    except Exception:
        return True
    return a.dtype.kind not in "fiu" or a.shape != (n,)


def finite(x) -> bool:
    with np.errstate(all="ignore"):
        return bool(np.all(np.isfinite(np.asarray(x, dtype=float))))


def bad_time(t) -> bool:
    if isinstance(t, (bool, np.bool_)) or not isinstance(t, (int, float, np.integer, np.floating)):
        return True
    try:
        return not math.isfinite(float(t))
    except OverflowError:
        return True


def refused_by_type(controller: hqp.Controller, op: tuple) -> type | None:
    """The error the call must raise for what its arguments are (StateError, TaskError), or
    None where that does not refuse it (its values still may: MeasurementError, a non-finite
    term)."""
    if op[0] == "compute":
        _, t, q, qdot, *torques = op
        external = controller.external
        needs = [
            external is not None and external.needs_measurement,  # tau_ext
            external is not None and external.needs_reported_torque,  # tau_applied
        ]
        if (
            bad_time(t)
            or not_real_numbers(q, N)
            or not_real_numbers(qdot, N)
            or any(
                (need if x is None else not_real_numbers(x, N) or not finite(x))
                for x, need in zip(torques, needs, strict=True)
            )
        ):
            return StateError
        return None
    if op[0] == "set_reference":
        _, name, *parts = op
        given = [x for x in parts if x is not None]
        if not (isinstance(name, str) and name == "tool_tip"):
            return TaskError
        if any(not_real_numbers(x, 3) or not finite(x) for x in given):
            return TaskError
    return None


def run(controllers: dict[str, hqp.Controller], program: list[tuple], reset: bool = True) -> list:
    """Make each call on both backends and check it as the module says; ``reset``: start from
    a reset (else from where the last program left the controllers, all four alike). Whether
    each call was accepted."""
    accepted = []
    for c in controllers.values():
        if reset:
            c.reset()
    py, cc = controllers["python fuzzed"], controllers["compiled fuzzed"]
    twins = [controllers["python twin"], controllers["compiled twin"]]
    diverged = False  # whether the backends' histories differ (a tick not compared)
    for step, op in enumerate(program):
        where = f"call {step} of {len(program)}: {op[0]}"
        (kind_py, a), (kind_cc, b) = call(py, op), call(cc, op)
        assert kind_py == kind_cc, (where, a, b)
        accepted.append(kind_py == "ok")
        expected = refused_by_type(py, op)
        if expected is not None:  # refused for its type, exactly so (not for a value)
            assert type(a) is expected, (where, a)
        elif kind_py == "refused":  # a value out of range, a non-finite term, a failed solve
            assert type(a) not in (StateError, TaskError), (where, a)
        if kind_py == "refused":
            assert type(a) is type(b), (where, a, b)
            if isinstance(a, (StateError, TaskError)) or "non-finite term" in str(a) + str(b):
                assert str(a) == str(b), where
            if isinstance(a, (StateError, TaskError)):
                continue  # refused before anything ran: the twins never see it
        elif op[0] == "reset":
            diverged = False
        elif op[0] == "compute" and not diverged:
            if comparable(a) and comparable(b):
                assert a.solution.statuses == b.solution.statuses, where
                assert _relative(a.tau_c, b.tau_c) <= TOLERANCE, (where, a.tau_c, b.tau_c)
            else:  # (the next ticks' observer and warm starts differ with this τ_c)
                diverged = True
        for fuzzed, twin in zip((py, cc), twins, strict=True):
            kind, c = call(twin, op)
            mine = a if fuzzed is py else b
            assert kind == kind_py, (where, fuzzed.backend, c)
            if kind == "ok" and op[0] == "compute":
                np.testing.assert_array_equal(mine.tau_c, c.tau_c, err_msg=where)
    return accepted


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("scenario", list(SCENARIOS))
def test_garbage_is_refused_with_the_projects_errors_and_changes_nothing(scenario, solver):
    controllers = rig(scenario, solver)

    @settings(SETTINGS, max_examples=EXAMPLES.get((scenario, solver), SETTINGS.max_examples))
    @given(programs())
    def check(program):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            run(controllers, program)

    check()


def _every_kind(valid: np.ndarray) -> list:
    """Every kind of garbage ``garbage`` draws from, made of one valid vector: each change of
    type or shape, each special value in each slot, a masked slot, and the objects."""
    n = valid.size
    kinds = [change(valid) for change in CHANGES.values()]
    kinds += [_put(valid, j, x) for j in range(n) for x in (np.nan, np.inf, -np.inf)]
    kinds += [_put(valid, k, x) for k, x in enumerate(SPECIAL)]  # (k: cycling through the slots)
    kinds += [_masked(valid, j) for j in range(n)]
    return kinds + OBJECTS + [[0.0] * k for k in range(2 * n) if k != n]


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("scenario", list(SCENARIOS))
def test_every_kind_of_garbage_in_every_argument(scenario, solver):
    """Each kind once in each argument of a tick and of ``set_reference``, between two valid
    ticks (``run`` checks each call as above): every kind is met, whatever hypothesis draws."""
    controllers = rig(scenario, solver)
    q, qdot = hqp.initial_state(_scenario(scenario))
    tau_ext, applied = np.linspace(-5.0, 5.0, N), np.linspace(-10.0, 10.0, N)
    ticks = [("compute", 0.5, q, qdot, tau_ext, applied),
             ("compute", 0.501, q + 1e-4, qdot, tau_ext, applied)]  # fmt: skip
    bad = [("compute", t, q, qdot, tau_ext, applied) for t in [*ACCEPTED_TIMES, *REFUSED_TIMES]]
    bad += [("compute", 0.5, x, qdot, tau_ext, applied) for x in _every_kind(q)]
    bad += [("compute", 0.5, q, x, tau_ext, applied) for x in _every_kind(qdot)]
    bad += [("compute", 0.5, q, qdot, x, applied) for x in [None, *_every_kind(tau_ext)]]
    bad += [("compute", 0.5, q, qdot, tau_ext, x) for x in [None, *_every_kind(applied)]]
    point = np.array([0.0, 0.52, 0.08])
    for x in [*_every_kind(point), [1e300, 0.0, 0.0], [0.0, 1e308, 0.0]]:
        bad += [("set_reference", "tool_tip", x, None, None)]
        bad += [("set_reference", "tool_tip", point, x, None)]
        bad += [("set_reference", "tool_tip", point, None, x)]
    bad += [("set_reference", name, point, None, None) for name in NAMES]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        accepted = True
        for op in bad:  # (from a reset only after an accepted op: it costs a cold solve)
            accepted = run(controllers, [ticks[0], op, ticks[1]], reset=accepted)[1]


def test_int_arrays_and_lists_are_converted_and_give_the_float_torque():
    """The documented conversions: an int array, a list, float32 widened exactly, a masked
    array with nothing masked, a non-contiguous view: the torque of the float64 array."""
    for backend in ("python", "compiled"):
        c = rig("paper", "projector")[f"{backend} fuzzed"]
        q = np.array([0.0, 1.0, 0.0, -1.0, 0.0, 1.0, 0.0])
        v = np.zeros(N)
        c.reset()
        expected = c.compute(1, q, v).tau_c
        for same_q in (q.astype(int), q.tolist(), q.astype(np.float32), np.ma.masked_array(q),
                       np.repeat(q, 2)[::2], q.astype(">f8")):  # fmt: skip
            c.reset()
            np.testing.assert_array_equal(c.compute(1.0, same_q, v).tau_c, expected)
