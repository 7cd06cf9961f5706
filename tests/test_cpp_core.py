"""The core without Python: include/hqp/'s headers include nothing of Python or nanobind, and a
C++ program (tests/cpp/paper_controller.cpp) that builds the paper's controller from C++ alone
(the robot from its MJCF, the stack from the parameters of the Python controller of
configs/paper.yaml, with the projector or with the cascade and joint limits) computes the
torques of the Python tick.

The program is built once per session with CMake against the wheels' C++ libraries (about a
minute on two cores: the test that runs it is slow); it counts the heap allocations of each
tick, and after the first there are none.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import hqp
from hqp.sim.run import simulate

ROOT = Path(__file__).resolve().parents[1]
CORE = ROOT / "include" / "hqp"
PROGRAM = ROOT / "tests" / "cpp"

#: relative agreement of tau_c with the Python tick (max |Δτ_c| / ‖τ_c‖∞ per tick)
TOLERANCE = 1e-9


# --- the headers ------------------------------------------------------------------------------


def test_core_headers_include_nothing_of_python():
    headers = sorted(CORE.glob("*.hpp"))
    assert {"state.hpp", "tasks.hpp", "projector.hpp", "tick.hpp"} <= {h.name for h in headers}
    include = re.compile(r"^\s*#\s*include\s*[<\"]([^>\"]+)[>\"]", re.MULTILINE)
    python = re.compile(r"python|nanobind|pybind|numpy", re.IGNORECASE)
    api = re.compile(r"\b(Py[A-Z_]\w*|NB_\w+|nb::|nanobind::|pybind11::)")
    for header in headers:
        text = header.read_text()
        includes = include.findall(text)
        assert includes, header.name
        bad = [name for name in includes if python.search(name)]
        assert not bad, f"{header.name} includes {bad}"
        code = re.sub(r"//[^\n]*|/\*.*?\*/", "", text, flags=re.DOTALL)  # (comments may say it)
        assert not api.search(code), f"{header.name} uses {api.search(code).group(0)}"


# --- the program ------------------------------------------------------------------------------


def _compiler() -> str | None:
    for name in (os.environ.get("CXX"), "c++", "g++", "clang++"):
        if name and shutil.which(name):
            return name
    return None


@pytest.fixture(scope="module")
def program(tmp_path_factory) -> tuple[Path, float]:
    """The built program and its build time [s]."""
    cmake = shutil.which("cmake")
    if cmake is None or _compiler() is None:
        pytest.skip("the C++ core's program needs cmake and a C++ compiler (none found)")
    prefix = subprocess.run(
        [sys.executable, "-m", "cmeel", "cmake"], capture_output=True, text=True, check=True
    ).stdout.strip()
    build = tmp_path_factory.mktemp("paper_controller")
    configure = [cmake, "-S", str(PROGRAM), "-B", str(build), f"-DCMAKE_PREFIX_PATH={prefix}"]
    # (HQP_WERROR: a compiler warning in our own code fails this build, so CI catches it here)
    configure += ["-DCMAKE_BUILD_TYPE=Release", "-DHQP_WERROR=ON"]
    if shutil.which("ninja"):
        configure += ["-G", "Ninja"]
    start = time.perf_counter()
    for command in (configure, [cmake, "--build", str(build), "--parallel", "2"]):
        done = subprocess.run(command, capture_output=True, text=True, timeout=1800)
        if done.returncode != 0:
            pytest.fail(
                f"{' '.join(command[:2])} failed:\n{done.stdout[-6000:]}{done.stderr[-6000:]}"
            )
    return build / "paper_controller", time.perf_counter() - start


def _numbers(values) -> str:
    return " ".join(repr(float(x)) for x in np.ravel(values))


def _legs(part) -> list[str]:
    """The program's legs of one part of a point reference (tasks.references' built objects)."""
    from hqp.tasks import references as refs

    if isinstance(part, refs._Line):
        return [f"line {_numbers([*part.start, *part.goal, part.t_start, part.t_end])}"]
    if isinstance(part, refs._Waypoints):
        return [leg for line in part.legs for leg in _legs(line)]
    if isinstance(part, refs._Circle):
        c = part
        values = [*c.e1, *c.e2, *c.centre, c.radius, c.phase, c.t_start, c.t_end, c.omega, c.ramp]
        return [f"circle {_numbers(values)}"]
    raise NotImplementedError(f"no leg for {type(part).__name__}")


def parameters(scenario: hqp.Scenario, controller: hqp.Controller) -> str:
    """The program's parameter file: the robot as the scenario sets it up (the program loads
    it from the MJCF itself), the controller's flags and each task's gains and reference read
    from the Python controller built from the scenario, so that both use the same numbers."""
    from hqp.tasks import references as refs
    from hqp.tasks.cartesian_impedance import CartesianImpedance
    from hqp.tasks.joint_compliance import JointCompliance
    from hqp.tasks.rcm import Rcm

    rc, cc = scenario.robot, scenario.controller
    robot = hqp.build_robot(rc)
    assert controller.external is None
    lines = [
        f"mjcf {robot.source}",
        f"base_position {_numbers(rc.base.position)}",
        f"base_rpy_deg {_numbers(rc.base.rpy_deg)}",
        f"tool_length {float(rc.tool.length)!r}",
        f"armature {_numbers(robot.armature)}",
        f"model_error {_numbers([cc.model_error.mass_scale, cc.model_error.inertia_scale])}",
        f"torque_scale {float(rc.torque_limits.scale)!r}",
        f"gravity {int(controller.gravity)}",
        f"coriolis {int(controller.coriolis)}",
        f"rank_tol {float(controller.solver.rank_tol)!r}",
    ]
    if rc.torque_limits.per_joint is not None:
        lines.append(f"torque_per_joint {_numbers(rc.torque_limits.per_joint)}")
    if scenario.scene.trocar is not None:
        lines.append(f"trocar {_numbers(scenario.scene.trocar)}")
    if controller.friction is not None:
        lines.append(f"friction {_numbers(controller.friction)}")
    if controller.ranges is not None:
        r = controller.ranges
        lines.append(f"ranges {_numbers([r.q_tolerance, r.velocity_factor])}")
    if controller.solver.name == "cascade_qp":
        s = controller.solver
        weight = [] if s.task_weight is None else [s.task_weight]
        engine = [float(s.active_set)]
        lines.append(f"cascade {_numbers([s.rank_tol, s.max_iter, s.eps_abs, *engine, *weight])}")
    if controller.joint_limits is not None:
        jl = controller.joint_limits
        limits = [*jl.q_lower, *jl.q_upper, *jl.velocity, *jl.deceleration, jl.period]
        lines.append(f"joint_limits {_numbers(limits)}")
    for task in controller.tasks:
        if isinstance(task, CartesianImpedance):
            lines += [
                f"task cartesian_impedance {task.name}",
                f"frame {task.frame}",
                f"K {_numbers(task.K)}",
                f"D {_numbers(task.D)}",
                f"feedforward {int(task.feedforward_enabled)}",
            ]
            built = task.reference._reference
            parts = built.parts if isinstance(built, refs._Sequence) else [(0.0, built)]
            for start, part in parts:
                lines += [f"part {float(start)!r}", *_legs(part)]
        elif isinstance(task, Rcm):
            m = task.dim
            lines += [
                f"task rcm {task.name}",
                f"vector {int(task.formulation == 'vector')}",
                f"K {_numbers(task.K * np.eye(m))}",
                f"D {_numbers(task.D * np.eye(m))}",
                f"eps {float(task.eps)!r}",
            ]
        elif isinstance(task, JointCompliance):
            lines += [
                f"task joint_compliance {task.name}",
                f"K {_numbers(task.K)}",
                f"d {task.d!r}",
            ]
            if task.q_fixed is not None:
                lines.append(f"q_fixed {_numbers(task.q_fixed)}")
            elif task.t_latch is not None:
                lines.append(f"t_latch {float(task.t_latch)!r}")
        else:
            raise NotImplementedError(f"the program builds no {type(task).__name__}")
    return "\n".join(lines) + "\n"


def paper_states(scenario: hqp.Scenario) -> list[tuple[float, np.ndarray, np.ndarray]]:
    """20 states (t, q, q̇) of the controller: every other tick of the first 20 ms of the
    closed loop (the tip at the trocar, the hierarchy's rows dependent), then 10 random ones in
    range over 2.65-3.1 s, across the posture's latch at 2.7 s."""
    log = simulate(scenario, duration=0.02).log
    states = [(float(log["t"][k]), log["q"][k], log["qdot"][k]) for k in range(0, 20, 2)]
    robot = hqp.build_robot(scenario.robot)
    rng = np.random.default_rng(11)
    for t in np.linspace(2.65, 3.1, 10):
        q = rng.uniform(robot.q_lower + 0.05, robot.q_upper - 0.05)
        qdot = rng.uniform(-0.5, 0.5) * robot.velocity_limits
        states.append((float(t), q, qdot))
    return states


def allocation_stacks(trace: str) -> dict[int, list[str]]:
    """Per tick, the call stacks of its allocations (the program's HQP_TRACE_ALLOCATIONS
    output: "tick I", then each stack followed by "--")."""
    stacks: dict[int, list[str]] = {}
    tick, lines = 0, []
    for line in trace.splitlines():
        if re.fullmatch(r"tick \d+", line):
            tick, lines = int(line.split()[1]), []
        elif line == "--":
            stacks.setdefault(tick, []).append("\n".join(lines))
            lines = []
        else:
            lines.append(line)
    return stacks


def cascade_with_limits(scenario: hqp.Scenario, engine: str = "proxsuite") -> hqp.Scenario:
    """The paper's scenario with the cascade (the task objective, the QP ``engine``) and
    lateral.yaml's joint limits: every part of the cascade runs (the torque box, the joint
    rows, the objective)."""
    data = scenario.model_dump()
    lateral = hqp.load_scenario(ROOT / "configs" / "lateral.yaml").model_dump()
    data["controller"]["solver"] = "cascade_qp"
    data["controller"]["qp"] = {**lateral["controller"]["qp"], "engine": engine}
    data["controller"]["joint_limits"] = lateral["controller"]["joint_limits"]
    return hqp.parse_scenario(data, "paper, cascade with joint limits")


@pytest.mark.slow
@pytest.mark.parametrize("solver", ["projector", "cascade proxsuite", "cascade active_set"])
def test_paper_controller_from_cpp_matches_the_python_tick(
    program, tmp_path, paper_scenario, record_property, solver
):
    executable, build_time = program
    if solver == "projector":
        scenario = paper_scenario
    else:
        scenario = cascade_with_limits(paper_scenario, solver.split()[1])
    controller = hqp.build_controller(scenario, backend="python")
    assert controller.backend == "python"
    states = paper_states(scenario)
    (tmp_path / "parameters.txt").write_text(parameters(scenario, controller))
    (tmp_path / "states.txt").write_text(
        "".join(f"{_numbers([t, *q, *qdot])}\n" for t, q, qdot in states)
    )
    done = subprocess.run(
        [executable, tmp_path / "parameters.txt", tmp_path / "states.txt", tmp_path / "out.txt"],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "HQP_TRACE_ALLOCATIONS": "1"},
    )
    assert done.returncode == 0, done.stderr[-4000:]
    lines = [line.split() for line in (tmp_path / "out.txt").read_text().splitlines()]

    # the allocation counter counts known allocations: one malloc, one operator new, one malloc
    # inside glibc (strdup: the interposition reaches shared libraries), and pinocchio::Data's
    assert lines[0][0] == "check"
    malloc, new, libc, data = (int(x) for x in lines[0][1:])
    assert (malloc, new, libc) == (1, 1, 1) and data >= 1

    ticks = lines[1:]
    assert len(ticks) == len(states)
    allocations = [int(tick[2]) for tick in ticks]
    tau_cpp = np.array([[float(x) for x in tick[3:]] for tick in ticks])
    tau_py = np.array([controller.compute(t, q, qdot).tau_c for t, q, qdot in states])
    relative = np.abs(tau_cpp - tau_py).max(axis=1) / np.abs(tau_py).max(axis=1)
    print(
        f"\npaper_controller ({solver}): built in {build_time:.0f} s; tau_c within "
        f"{relative.max():.2e} relative of the Python tick over {len(states)} ticks; heap "
        f"allocations per tick after the first: {allocations[1:]} (the first: {allocations[0]})"
    )
    assert relative.max() <= TOLERANCE, relative
    record_property("cpp_build_seconds", round(build_time, 1))
    record_property("cpp_max_relative_difference", float(relative.max()))
    record_property("cpp_allocations_per_tick", allocations)
    # after its first call the tick allocates no heap memory of its own (its matrices have a
    # maximum size, types.hpp's kMaxSize; the QPs and row bases are allocated on the first
    # call). ProxSuite's dense solver allocates inside its iterations (its PrimalLDLT
    # refactorisation forms the KKT matrix through Eigen temporaries): its allocations are told
    # apart by their call stacks. The active-set engine solves its levels in place: none at all
    stacks = allocation_stacks(done.stderr)
    assert [len(stacks.get(k, [])) for k in range(1, len(states) + 1)] == allocations
    ours = {k: [s for s in stacks[k] if "proxsuite" not in s] for k in stacks if k > 1}
    assert not any(ours.values()), next(s[0] for s in ours.values() if s)
    proxsuite = [len(stacks.get(k, [])) for k in range(2, len(states) + 1)]
    print(f"ProxSuite's allocations per tick after the first: {proxsuite}")
    record_property("cpp_proxsuite_allocations_per_tick", proxsuite)
    if solver != "cascade proxsuite":
        assert not any(allocations[1:]), allocations


def test_parameters_are_the_python_controllers(paper_scenario):
    """The parameter file holds the paper's stack, in order, with the Python tasks' numbers."""
    controller = hqp.build_controller(paper_scenario, backend="python")
    text = parameters(paper_scenario, controller)
    blocks = re.findall(r"^task (\S+) (\S+)$", text, re.MULTILINE)
    assert blocks == [
        ("cartesian_impedance", "tool_tip"),
        ("rcm", "rcm"),
        ("joint_compliance", "posture"),
    ]
    values = dict(line.split(" ", 1) for line in text.splitlines() if not line.startswith("task"))
    assert values["tool_length"] == "0.1742" and values["base_rpy_deg"] == "0.0 0.0 180.0"
    assert values["t_latch"] == "2.7" and values["d"] == "30.0"
    assert values["line"] == "0.0 0.5 0.1 0.0 0.55 0.05 0.0 2.0"
    assert Path(values["mjcf"]).is_file()
