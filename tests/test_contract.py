"""The tick's contract: what imports what, one computation of each quantity per tick, the
task base class's law, the solvers' per-level status, and the project's exceptions."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path
from typing import Literal

import numpy as np
import pinocchio as pin
import pytest
from conftest import CONFIGS, ROOT, random_configuration, reported_torque

import hqp
import hqp.core.linalg
import hqp.model.state
from hqp.config.build import solver_from_config
from hqp.core.contract import LevelStatus, TorqueLimits
from hqp.core.errors import ControllerError, SolverError, StateError
from hqp.sim.run import simulate
from hqp.solvers.cascade import CascadeQPSolver
from hqp.solvers.projector import ProjectorOptions
from hqp.solvers.registry import SOLVERS, build_solver
from hqp.tasks import TASK_TYPES, JointCompliance
from hqp.tasks.base import Target, Task, TaskConfig

#: what a solver module must not load: the simulator, plotting, the tasks, the robot loader,
#: the configuration
HEAVY = (
    "mujoco",
    "matplotlib",
    "hqp.tasks",
    "hqp.robots",
    "hqp.config.scenario",
    "hqp.config.build",
)

#: the layers of ``hqp``, bottom up: a module may import its own folder and the layers below,
#: never a layer above nor a sibling of its own rank (README, "Layout")
LAYERS: tuple[tuple[str, ...], ...] = (
    ("hqp.core",),
    ("hqp.model", "hqp.solvers", "hqp.robots"),
    ("hqp.tasks",),
    ("hqp.runtime", "hqp._core"),
    ("hqp.config",),
    ("hqp.sim",),
    ("hqp.viz", "hqp.arms"),
    ("hqp.apps",),
)
RANK = {folder: rank for rank, folders in enumerate(LAYERS) for folder in folders}
#: folders of one rank that may use each other (the compiled module is the runtime's)
SAME_LAYER = {frozenset({"hqp.runtime", "hqp._core"})}


@pytest.mark.parametrize(
    "module",
    [
        "hqp.tasks",
        "hqp.solvers.projector",
        "hqp.solvers.cascade",
        "hqp.core.linalg",
        "hqp.core.contract",
    ],
)
def test_each_module_imports_on_its_own(module):
    code = f"import sys, {module}\nprint(','.join(m for m in {HEAVY!r} if m in sys.modules))"
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=False
    )
    assert done.returncode == 0, done.stderr
    if module != "hqp.tasks":  # a solver module loads none of them
        assert done.stdout.strip() == "", f"{module} loads {done.stdout.strip()}"
    else:  # the tasks need the state, not the simulator or the configuration
        assert set(done.stdout.strip().split(",")) <= {"hqp.tasks", ""}


def _library_files() -> list[Path]:
    """hqp's modules, the task and robot folders through the package's links to them."""
    top = ROOT / "hqp"
    files = [p for p in top.rglob("*.py") if p.relative_to(top).parts[0] not in {"tasks", "robots"}]
    for linked in ("tasks", "robots"):
        assert (top / linked).resolve() == ROOT / linked, f"hqp/{linked} is not ../{linked}"
        files += [
            top / linked / p.relative_to(ROOT / linked) for p in (ROOT / linked).rglob("*.py")
        ]
    return files


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path, modules: set[str], everywhere: bool = False) -> set[str]:
    """The project modules ``path`` imports: with ``everywhere`` every import statement of the
    file (in functions and under ``if TYPE_CHECKING`` too), else those that run when it is
    imported (module level), with the packages that importing them initialises first (``import
    hqp.model.state`` runs ``hqp/__init__.py``), except its own."""
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    tree = ast.parse(path.read_text())
    nodes = ast.walk(tree) if everywhere else iter(tree.body)
    found = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                base = f"{anchor}.{base}" if base else anchor
            targets = [
                f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base for a in node.names
            ]
        else:
            continue
        found |= {t for t in targets if t in modules}
    own = {name.rsplit(".", k)[0] for k in range(name.count(".") + 1)}  # itself, its packages
    parents = {t.rsplit(".", k)[0] for t in found for k in range(1, t.count(".") + 1)}
    return (found | parents) - own


def _layer(module: str) -> str | None:
    """The layer folder of ``module`` (``hqp.solvers.cascade`` → ``hqp.solvers``); None for the
    package's facade ``hqp`` itself."""
    parts = module.split(".")
    return ".".join(parts[:2]) if len(parts) > 1 else None


def test_every_module_sits_in_a_layer():
    modules = {_module_name(p) for p in _library_files()}
    unplaced = sorted(m for m in modules if m != "hqp" and _layer(m) not in RANK)
    assert not unplaced, f"modules outside the layers {sorted(RANK)}: {unplaced}"


def test_a_module_imports_only_its_own_layer_and_those_below():
    """Every import statement counts: module level, in functions and type-only ones."""
    files = _library_files()
    modules = {_module_name(p) for p in files} | {"hqp._core"}
    wrong = []
    for path in files:
        name = _module_name(path)
        layer = _layer(name)
        if layer is None:  # the facade (hqp/__init__.py) exports from every layer, lazily
            continue
        for target in sorted(_imports(path, modules, everywhere=True)):
            other = _layer(target)
            if other is None or other == layer or frozenset({layer, other}) in SAME_LAYER:
                continue
            if RANK[other] >= RANK[layer]:
                wrong.append(f"{name} ({layer}) imports {target} ({other})")
    assert not wrong, "imports against the layers:\n" + "\n".join(wrong)


def test_the_package_has_no_import_cycles():
    files = _library_files()
    modules = {_module_name(p) for p in files}
    graph = {_module_name(p): _imports(p, modules) for p in files}
    assert graph["hqp.core.contract"] <= {"hqp.core", "hqp.core.errors", "hqp.core.linalg"}
    state: dict[str, int] = {}  # 1: on the current path, 2: done

    def visit(node: str, path: list[str]) -> None:
        state[node] = 1
        for child in sorted(graph[node]):
            if state.get(child) == 1:
                cycle = [*path[path.index(child) :], child] if child in path else [node, child]
                pytest.fail("import cycle: " + " -> ".join(cycle))
            if child not in state:
                visit(child, [*path, child])
        state[node] = 2

    for module in sorted(graph):
        if module not in state:
            visit(module, [module])


def _count_calls(monkeypatch, owner, name: str) -> dict:
    calls = {"n": 0}
    inner = getattr(owner, name)

    def counted(*args, **kwargs):
        calls["n"] += 1
        return inner(*args, **kwargs)

    monkeypatch.setattr(owner, name, counted)
    return calls


@pytest.mark.parametrize("solver", list(SOLVERS))
def test_each_quantity_is_computed_once_per_tick(monkeypatch, solver):
    """paper_improved: 3 levels and the external compensation of the top 2 (its observer on the
    reported torque, given as a run gives it). Per tick: one Pinocchio pass, one measurement
    check, one row basis per level below the top (the compensation shares the solver's), one
    Dynamics."""
    scenario = hqp.load_scenario(CONFIGS / "paper_improved.yaml")
    controller = hqp.build_controller(scenario, solver, backend="python")
    q0, v0 = hqp.initial_state(scenario)
    counts = {
        "pinocchio": _count_calls(monkeypatch, pin, "computeAllTerms"),
        "row_basis": _count_calls(monkeypatch, hqp.core.linalg, "row_basis"),
        "check": _count_calls(monkeypatch, type(controller.ranges), "check"),
        "validated": _count_calls(monkeypatch, hqp.model.state.RobotState, "validated"),
        "dynamics": _count_calls(monkeypatch, sys.modules["hqp.runtime.controller"], "Dynamics"),
    }
    ticks = 5
    for k in range(ticks):
        controller.compute(0.001 * k, q0 + 1e-4 * k, v0 + 1e-3, None, reported_torque(controller))
    per_tick = {name: c["n"] / ticks for name, c in counts.items()}
    assert per_tick == {"pinocchio": 1, "row_basis": 2, "check": 1, "validated": 0, "dynamics": 1}


class _ElbowHeightConfig(TaskConfig):
    type: Literal["elbow_height"]
    height: float
    stiffness: float
    damping: float


class _ElbowHeight(Task):
    """A task written as a user would: the height of link_4's origin held at a value. Only its
    kinematics and target; the base class owns F = K (t_d − t) + D (ṫ_d − J q̇)."""

    Config = _ElbowHeightConfig
    quantity = "elbow.height"

    def __init__(self, config, initial):
        super().__init__(config, initial)
        self.K, self.D = config.stiffness, config.damping
        self._target = Target(np.array([config.height]), np.zeros(1))

    @property
    def dim(self) -> int:
        return 1

    def kinematics(self, state):
        model, data = state.model, state.data
        frame = model.getFrameId("link_4")
        J = pin.getFrameJacobian(model, data, frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        return np.array([data.oMf[frame].translation[2]]), J[2:3]

    def target(self, state, t):
        return self._target


def test_a_task_is_its_kinematics_and_target_the_base_owns_the_law(paper_robot):
    rng = np.random.default_rng(7)
    model = paper_robot.pin_model
    state = hqp.model.state.RobotState(model, ("tool_tip", "link_4"), paper_robot.tool_length)
    config = _ElbowHeightConfig(
        name="elbow", type="elbow_height", height=0.4, stiffness=300.0, damping=20.0
    )
    posture_config = JointCompliance.Config(
        name="posture",
        type="joint_compliance",
        stiffness=50.0,
        damping_ratio=5.0,
        reference={"type": "initial"},
    )
    for _ in range(5):
        q = random_configuration(paper_robot, rng)
        v = rng.normal(size=7)
        state.update(q, v)
        task = _ElbowHeight(config, state)
        term = task.compute(state, 0.0)
        data = model.createData()
        pin.framesForwardKinematics(model, data, q)
        z = data.oMf[model.getFrameId("link_4")].translation[2]
        J = pin.computeFrameJacobian(
            model, data, q, model.getFrameId("link_4"), pin.LOCAL_WORLD_ALIGNED
        )[2]
        np.testing.assert_allclose(term.value, [z], atol=1e-12)
        np.testing.assert_allclose(term.error, [0.4 - z], atol=1e-12)
        np.testing.assert_allclose(term.F, 300.0 * (0.4 - z) - 20.0 * (J @ v), rtol=1e-12)
        # and it runs in a hierarchy with both solvers, which agree
        posture = JointCompliance(posture_config, state)
        terms = [term, posture.compute(state, 0.0)]
        dyn = hqp.core.contract.Dynamics(state.M, state.M_chol, state.M_inv, state.h)
        limits = TorqueLimits(-1e4 * np.ones(7), 1e4 * np.ones(7))
        taus = [cls([1, 7]).solve(terms, dyn, limits=limits).tau for cls in _solver_classes()]
        np.testing.assert_allclose(taus[0], taus[1], rtol=1e-8, atol=1e-9)


def _solver_classes():
    from hqp.solvers.registry import solver_class

    return [solver_class(name) for name in SOLVERS]


def test_every_registered_task_declares_its_schema_and_checks():
    for name, cls in TASK_TYPES.items():
        assert cls.Config.model_fields["type"].annotation == Literal[name]  # type: ignore[comparison-overlap]
        assert issubclass(cls, Task) and callable(cls.check)


def test_every_registered_task_has_a_cpp_twin_or_says_why_not():
    """A task type either declares its compiled twin (``Task.compiled_twin``) or carries the
    notice (``python_only``) that a stack with it runs in Python."""
    missing = [
        name
        for name, cls in TASK_TYPES.items()
        if not cls.has_compiled_twin() and not cls.python_only
    ]
    assert not missing, f"task types with neither a C++ twin nor a notice: {missing}"


def test_each_shipped_tasks_twin_names_a_method_of_the_compiled_tick():
    from hqp.runtime.compiled import load_core

    core = load_core()
    if core is None:
        pytest.skip("the compiled module hqp._core is not built")
    seen = set()
    for config in sorted(CONFIGS.glob("*.yaml")):
        controller = hqp.build_controller(hqp.load_scenario(config), backend="python")
        for task in controller.tasks:
            twin = task.compiled_twin()
            assert twin is not None and hasattr(core.Tick, twin.method), (config.name, task.name)
            seen.add(type(task).__name__)
    # (tests/test_compiled.py builds every type in the compiled tick against the Python one)
    assert seen >= {"Rcm", "CartesianImpedance", "JointCompliance", "PlaneFixture"}


def test_a_task_without_a_twin_runs_in_python_with_its_notice(paper_scenario):
    from hqp.runtime.compiled import unsupported

    controller = hqp.build_controller(paper_scenario, backend="python")
    task = controller.tasks[1]

    class NoTwin(type(task)):  # type: ignore[misc]
        python_only = "is written in Python only (a test's task)"

        def compiled_twin(self):
            return None

    task.__class__ = NoTwin
    reason = unsupported(controller)
    if reason != "the compiled module hqp._core is not built":
        assert reason == f"task {task.name!r} (NoTwin) is written in Python only (a test's task)"


def test_solver_registry_and_factory(paper_scenario):
    cc = paper_scenario.controller
    for name in SOLVERS:
        solver = solver_from_config(name, [3, 1, 7], cc)
        assert solver.name == name and solver.rank_tol == cc.rank_tolerance
    with pytest.raises(SolverError, match="unknown solver 'qp'; available: projector, cascade_qp"):
        build_solver("qp", [3], ProjectorOptions())


def test_projector_reports_every_level_solved(paper_scenario):
    controller = hqp.build_controller(paper_scenario, backend="python")
    out = controller.compute(0.0, *hqp.initial_state(paper_scenario))
    assert out.solution.statuses == (LevelStatus.SOLVED,) * 3 and out.solution.ok
    assert out.solution.iterations == (0, 0, 0)


def test_the_run_log_reads_each_tasks_reference_value_and_error(paper_scenario):
    result = simulate(paper_scenario, duration=0.05)
    log = result.log
    for name in result.task_names:
        np.testing.assert_allclose(
            log[f"error_{name}"], log[f"reference_{name}"] - log[f"value_{name}"], atol=1e-15
        )
    np.testing.assert_array_equal(log["tooltip_ref"], log["reference_tool_tip"])
    np.testing.assert_array_equal(log["q_d"], log["reference_posture"])


def test_errors_inside_a_tick_are_the_projects(paper_scenario, monkeypatch):
    controller = hqp.build_controller(paper_scenario, backend="python")
    q0, v0 = hqp.initial_state(paper_scenario)
    with pytest.raises(StateError, match="q must be an array of 7 real numbers"):
        controller.compute(0.0, ["a"] * 7, v0)
    with pytest.raises(StateError, match="shape"):
        controller.compute(0.0, q0[:6], v0)

    def broken(state):
        raise ValueError("the task's math went wrong")

    monkeypatch.setattr(controller.tasks[1], "kinematics", broken)
    with pytest.raises(ControllerError, match=r"failed at t = 0\.0000 s: ValueError: the task's"):
        controller.compute(0.0, q0, v0)


def test_a_non_finite_task_term_is_a_controller_error_for_both_solvers(paper_scenario, monkeypatch):
    """The controller refuses the tick, naming the task, before any solver sees the term (a
    cascade given one directly falls back instead: ``INVALID_INPUT``, tests/test_cascade.py)."""
    for name in SOLVERS:
        controller = hqp.build_controller(paper_scenario, name, backend="python")
        q0, v0 = hqp.initial_state(paper_scenario)
        task = controller.tasks[1]
        inner = task.kinematics

        def nan_jacobian(state, inner=inner):
            value, J = inner(state)
            return value, np.full_like(J, np.nan)

        monkeypatch.setattr(task, "kinematics", nan_jacobian)
        with pytest.raises(ControllerError, match=r"task 'rcm' computed a non-finite term at t"):
            controller.compute(0.0, q0, v0)
        assert controller.last is None


def test_bad_limits_and_sizes_are_solver_errors():
    with pytest.raises(SolverError, match="lower < upper"):
        TorqueLimits(np.ones(7), np.ones(7))
    with pytest.raises(SolverError, match="non-empty list"):
        CascadeQPSolver([])


def test_controller_reset_forgets_the_warm_starts(paper_scenario):
    controller = hqp.build_controller(paper_scenario, "cascade_qp", backend="python")
    proxsuite = controller.solver.engine.solver.proxsuite
    proxsuite._warm.update({0, 1, 2})
    assert proxsuite.warm_levels == {0, 1, 2}
    controller.reset()
    assert not proxsuite.warm_levels
