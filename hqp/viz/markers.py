"""What a picture draws beyond MuJoCo's own geoms (``Markers``): the trocar, the tool-tip
reference's path and where it is now, the tool tip, every virtual fixture (red while active),
a floor; and the overlay's text and colour key. Sizes and positions in metres, world frame."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

from hqp.core.errors import RenderError
from hqp.sim.mujoco_plant import OBSTACLE_RGBA
from hqp.sim.runlog import QUANTITY_COLUMNS, segment_distance
from hqp.tasks.fixtures import PlaneFixture, RcmTolerance, SphereFixture
from hqp.viz.options import CAMERAS, CameraView

if TYPE_CHECKING:
    from hqp.config.scenario import Scenario
    from hqp.runtime.controller import Controller, ControlOutput
    from hqp.sim.mujoco_plant import MujocoPlant

#: how many points of the reference's path are drawn (a segment between each two)
PATH_SAMPLES = 120

_GEOM = mujoco.mjtGeom
TROCAR_RGBA = (0.15, 0.55, 1.0, 0.55)
PATH_RGBA = (1.0, 0.8, 0.1, 0.9)
REFERENCE_RGBA = (1.0, 0.8, 0.1, 0.45)
TIP_RGBA = (0.95, 0.15, 0.15, 1.0)
FIXTURE_RGBA = (1.0, 0.55, 0.1, 0.3)
FIXTURE_ACTIVE_RGBA = (0.95, 0.1, 0.1, 0.5)
FLOOR_RGBA = (0.72, 0.74, 0.78, 1.0)


# -- the scene's markers --------------------------------------------------------------------
def _add_geom(scene, kind: int, size, pos, mat, rgba, emission: float = 0.5) -> Any:
    """Append a geom to ``scene`` (an ``MjvScene``), lit by itself by ``emission`` (the model
    has the headlight only: a marker reads the same from every side); None once the scene is
    full."""
    if scene.ngeom >= scene.maxgeom:
        return None
    geom = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(
        geom,
        int(kind),
        np.asarray(size, dtype=float),
        np.asarray(pos, dtype=float),
        np.asarray(mat, dtype=float).ravel(),
        np.asarray(rgba, dtype=np.float32),
    )
    geom.emission = emission
    scene.ngeom += 1
    return geom


def _add_line(scene, a: np.ndarray, b: np.ndarray, width: float, rgba) -> None:
    """A line from a to b [m], ``width`` pixels wide (a line costs far less than a capsule)."""
    geom = _add_geom(scene, _GEOM.mjGEOM_LINE, (1, 0, 0), a, np.eye(3), rgba)
    if geom is not None:
        mujoco.mjv_connector(geom, int(_GEOM.mjGEOM_LINE), width, a, b)


def _frame_along(axis: np.ndarray) -> np.ndarray:
    """A rotation matrix (row-major, 9) whose z axis is ``axis``."""
    quat, mat = np.zeros(4), np.zeros(9)
    mujoco.mju_quatZ2Vec(quat, np.asarray(axis, dtype=float))
    mujoco.mju_quat2Mat(mat, quat)
    return mat


@dataclass
class _Fixture:
    index: int  # in the controller's stack (and the tick's terms)
    kind: str  # "plane", "sphere", "rcm"
    centre: np.ndarray
    size: tuple[float, float, float]
    mat: np.ndarray
    margin: float  # [m] h below this: the fixture is drawn active


class Markers:
    """The geoms a picture adds to MuJoCo's scene of the plant, and the overlay's text.

    Built once per run from the plant at t = 0 and the controller's stack; ``add`` appends
    the geoms of tick ``out`` to an ``MjvScene``, ``text`` gives the overlay's lines."""

    def __init__(
        self, plant: MujocoPlant, controller: Controller, scenario: Scenario, duration: float
    ) -> None:
        self.plant, self.scenario = plant, scenario
        self.solver = controller.solver.name
        data = plant.data
        self._flange = plant.model.site("flange").id
        self._tip = plant.tool_tip_site
        tip0 = data.site_xpos[self._tip].copy()
        axis = tip0 - data.site_xpos[self._flange]
        self.axis = axis / max(float(np.linalg.norm(axis)), 1e-12)
        trocar = scenario.scene.trocar
        self.trocar = None if trocar is None else np.array(trocar, dtype=float)
        #: where a camera looks: the trocar (else the tool tip at t = 0), and the robot's base
        self.target = tip0 if self.trocar is None else self.trocar
        self.base = np.array(scenario.robot.base.position, dtype=float)
        self.tool_radius = float(scenario.robot.tool.radius)  # [m] (the tip's marker is larger)
        quantity = QUANTITY_COLUMNS["tooltip_ref"]
        tasks = list(controller.tasks)
        self.tip_task = next((i for i, t in enumerate(tasks) if t.quantity == quantity), None)
        self.path = self._reference_path(tasks, duration)
        self.fixtures = [f for i, task in enumerate(tasks) if (f := self._fixture(i, task))]
        self.fixture_names = [tasks[f.index].name for f in self.fixtures]
        self.events = list(scenario.events)

    def _reference_path(self, tasks: list, duration: float) -> np.ndarray | None:
        """The tool tip's reference over the run (points, (m, 3)), or None without one."""
        if self.tip_task is None:
            return None
        reference = getattr(tasks[self.tip_task], "reference", None)
        if not callable(reference):
            return None
        times = np.linspace(0.0, max(duration, 0.0), PATH_SAMPLES)
        points = np.array([reference(float(t)).value for t in times], dtype=float)
        keep = [0] + [
            i for i in range(1, len(points)) if np.linalg.norm(points[i] - points[i - 1]) > 1e-5
        ]
        return points[keep] if len(keep) > 1 else None

    def _fixture(self, index: int, task) -> _Fixture | None:
        margin = float(getattr(task, "margin", 0.0))
        if isinstance(task, PlaneFixture):
            size = (0.03, 0.03, 0.0004)
            return _Fixture(index, "plane", task.point, size, _frame_along(task.normal), margin)
        if isinstance(task, SphereFixture):
            r = float(task.radius)
            return _Fixture(index, "sphere", task.centre, (r, r, r), np.eye(3).ravel(), margin)
        if isinstance(task, RcmTolerance) and self.trocar is not None:
            r = float(task.tolerance)
            return _Fixture(index, "rcm", self.trocar, (r, r, r), np.eye(3).ravel(), margin)
        return None

    # -- per frame ------------------------------------------------------------------------
    def rcm_distance(self) -> float | None:
        """D [m]: the shaft's distance from the trocar now (None without a trocar)."""
        if self.trocar is None:
            return None
        sites = self.plant.data.site_xpos
        return segment_distance(self.trocar, sites[self._flange], sites[self._tip])

    def reference(self, out: ControlOutput | None) -> np.ndarray | None:
        """The tool tip's reference [m] at this tick, or None."""
        if out is None or self.tip_task is None:
            return None
        return np.asarray(out.terms[self.tip_task].reference, dtype=float)

    def add(self, scene, out: ControlOutput | None) -> None:
        """Append the markers of the tick ``out`` (None: the static ones) to ``scene``."""
        if self.trocar is not None:
            mat = _frame_along(self.axis)
            _add_geom(scene, _GEOM.mjGEOM_CYLINDER, (0.022, 0.0015, 0), self.trocar, mat,
                      TROCAR_RGBA)  # fmt: skip
        if self.path is not None:
            for a, b in zip(self.path[:-1], self.path[1:], strict=True):
                _add_line(scene, a, b, 3.0, PATH_RGBA)
        tip = self.plant.data.site_xpos[self._tip]
        _add_geom(scene, _GEOM.mjGEOM_SPHERE, (1.4 * self.tool_radius, 0, 0), tip, np.eye(3),
                  TIP_RGBA)  # fmt: skip
        reference = self.reference(out)
        if reference is not None:  # (a halo about the tip where it tracks)
            _add_geom(scene, _GEOM.mjGEOM_SPHERE, (2.0 * self.tool_radius, 0, 0), reference,
                      np.eye(3), REFERENCE_RGBA)  # fmt: skip
        for fixture in self.fixtures:
            active = out is not None and float(out.terms[fixture.index].value[0]) < fixture.margin
            kind = _GEOM.mjGEOM_BOX if fixture.kind == "plane" else _GEOM.mjGEOM_SPHERE
            rgba = FIXTURE_ACTIVE_RGBA if active else FIXTURE_RGBA
            _add_geom(scene, kind, fixture.size, fixture.centre, fixture.mat, rgba)

    def add_floor(self, scene) -> None:
        """A floor under the robot's base (the model has none), for depth: a thin box (a
        plane geom costs more to draw)."""
        centre = 0.5 * (self.base + self.target)
        centre[2] = self.base[2] - 0.005
        _add_geom(scene, _GEOM.mjGEOM_BOX, (0.9, 0.9, 0.005), centre, np.eye(3), FLOOR_RGBA, 0.3)

    def text(self, t: float, out: ControlOutput | None, label: str | None = None) -> list[str]:
        """The overlay's lines at time t [s]."""
        lines = [f"{label or f'{self.scenario.name} [{self.solver}]'}    t = {t:6.3f} s"]
        numbers = []
        D = self.rcm_distance()
        if D is not None:
            numbers.append(f"D = {1e3 * D:.3f} mm")
        reference = self.reference(out)
        if reference is not None:
            error = float(np.linalg.norm(reference - self.plant.data.site_xpos[self._tip]))
            numbers.append(f"tip error = {1e3 * error:.2f} mm")
        if numbers:
            lines.append("    ".join(numbers))
        for event in self.events:
            if event.t_start <= t <= event.t_end:
                lines.append(f"collision on {event.link}")
        if out is not None:
            for fixture, name in zip(self.fixtures, self.fixture_names, strict=True):
                h = float(out.terms[fixture.index].value[0])
                state = "active" if h < fixture.margin else "inactive"
                lines.append(f"fixture {name}: h = {1e3 * h:.2f} mm ({state})")
        return lines

    def key(self) -> list[tuple[str, tuple[float, ...]]]:
        """What the markers' colours mean, those in this scene only: (name, RGBA)."""
        entries: list[tuple[str, tuple[float, ...]]] = []
        if self.trocar is not None:
            entries.append(("trocar", TROCAR_RGBA))
        if self.path is not None:
            entries.append(("tip reference", PATH_RGBA))
        entries.append(("tool tip", TIP_RGBA))
        if self.events:
            entries.append(("obstacle", OBSTACLE_RGBA))
        if self.fixtures:
            entries += [("fixture", FIXTURE_RGBA), ("fixture, active", FIXTURE_ACTIVE_RGBA)]
        return entries

    def aim(self, camera, view: CameraView) -> None:
        """Point ``camera`` (an ``MjvCamera``) as ``view`` says."""
        if view.name is not None:
            model = self.plant.model
            if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, view.name) < 0:
                names = [model.camera(i).name for i in range(model.ncam)]
                raise RenderError(
                    f"camera {view.name!r}: no such camera in the model (it has: "
                    f"{', '.join(names) or 'none'}); use {' or '.join(CAMERAS)} or AZ,EL,DIST"
                )
            camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
            camera.fixedcamid = model.camera(view.name).id
            return
        camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        camera.lookat[:] = self.target + view.toward_base * (self.base - self.target)
        camera.lookat[:] += view.inward * self.axis
        camera.lookat[2] += view.lift
        camera.azimuth, camera.elevation = view.azimuth, view.elevation
        camera.distance = view.distance
