"""The variants of a sweep: the draws of one run within the ranges (``Perturbations``,
``hqp.apps.sweep.perturbations``).

Every draw comes from the run's own generator, in a fixed order: the events in file order (each
its window length, start, stiffness, depth and link), the model error (mass, then inertia
scale), the noise seed, then trocar offsets until one is reachable, the circles; then the
real-arm conditions, each only where its range is not zero: the command latency, the packet loss
(its fraction, then its seed), each joint's Coulomb friction, the payload's mass error; last,
with ``elbow``, the starting posture's elbow angle along the self-motion. Run i of
a seed is the same variant whatever else changes; reordering the draws changes every sweep's
table. (So a sweep without the real-arm ranges, the default, draws what it drew before they
existed: the same variants, the same table.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin

from hqp.apps.sweep.perturbations import Perturbations, SweepError, latency_periods
from hqp.apps.sweep.self_motion import elbow_angle, posture_at, self_motion
from hqp.config.build import build_robot, initial_state
from hqp.config.scenario import (
    CollisionEvent,
    LinkConfig,
    ModelErrorConfig,
    NoiseConfig,
    PlantConfig,
    RobotConfig,
    Scenario,
    SceneConfig,
    parse_scenario,
)
from hqp.model.state import TOOL_TIP
from hqp.tasks.references import circle_basis, circle_start

#: [rad] a re-solved q0 stays this far inside the joint limits
IK_MARGIN = math.radians(2.0)
#: how many trocar offsets to draw for one run before giving up on a reachable one
IK_ATTEMPTS = 50


@dataclass(frozen=True)
class Variant:
    """One run of a sweep: its scenario and the parameters drawn for it."""

    index: int
    scenario: Scenario
    parameters: dict


# -- the trocar's move ----------------------------------------------------------------------
def shifted_start(robot, q0: np.ndarray, offset: np.ndarray) -> np.ndarray | None:
    """q near q0 [rad] with the tool tip moved by ``offset`` [m] (W) and the tool's orientation
    kept, within the joint limits less ``IK_MARGIN``; None if there is none nearby.

    Damped least squares on the tip's 6-D pose error (Pinocchio's ``log6``), from q0.
    """
    model = robot.pin_model
    data = model.createData()
    fid = model.getFrameId(TOOL_TIP)
    pin.framesForwardKinematics(model, data, q0)
    start = data.oMf[fid]
    target = pin.SE3(start.rotation.copy(), start.translation + np.asarray(offset, dtype=float))
    lower, upper = robot.q_lower + IK_MARGIN, robot.q_upper - IK_MARGIN
    q = np.clip(np.asarray(q0, dtype=float).copy(), lower, upper)
    for _ in range(200):
        pin.framesForwardKinematics(model, data, q)
        error = data.oMf[fid].actInv(target)
        e = pin.log6(error).vector  # [v; ω] in the tip frame
        if np.linalg.norm(e[:3]) < 1e-9 and np.linalg.norm(e[3:]) < 1e-8:
            return q
        J = pin.computeFrameJacobian(model, data, q, fid, pin.ReferenceFrame.LOCAL)
        J = pin.Jlog6(error.inverse()) @ J
        dq = J.T @ np.linalg.solve(J @ J.T + 1e-8 * np.eye(6), e)
        q = np.clip(q + dq, lower, upper)
    return None


def _shift_reference(reference, offset: np.ndarray):
    """A Cartesian reference moved by ``offset`` [m] ('initial' points move with q0)."""

    def moved(point):
        return point if point == "initial" else [float(x) for x in np.asarray(point) + offset]

    update: dict = {}
    for key in ("point", "start", "goal", "centre"):
        value = getattr(reference, key, None)
        if isinstance(value, list):
            update[key] = moved(value)
    if getattr(reference, "points", None) is not None:
        update["points"] = [moved(p) for p in reference.points]
    if getattr(reference, "segments", None) is not None:
        update["segments"] = [_shift_reference(s, offset) for s in reference.segments]
    return reference.model_copy(update=update)


def _ball(rng: np.random.Generator, radius: float) -> np.ndarray:
    """A point uniform in the ball of ``radius`` about 0 (three normals, then one uniform)."""
    direction = rng.normal(size=3)
    direction /= np.linalg.norm(direction)
    return radius * rng.uniform() ** (1.0 / 3.0) * direction


# -- the draws of one run, in the order they are drawn --------------------------------------
def _draw_events(
    scenario: Scenario, rng: np.random.Generator, p: Perturbations
) -> tuple[list[CollisionEvent], dict]:
    """The collisions moved in time, their magnitude and link redrawn; their parameters."""
    events, params = [], {}
    for i, event in enumerate(scenario.events):
        length = (event.t_end - event.t_start) * rng.uniform(*p.length_scale)
        t_start = max(0.0, event.t_start + rng.uniform(-p.timing_s, p.timing_s))
        if t_start >= scenario.simulation.duration:  # it has to start within the run
            t_start = event.t_start
        lo, hi = np.log(p.stiffness_scale)
        update = {  # (drawn in this order: stiffness, depth, link)
            "t_start": float(t_start),
            "t_end": float(t_start + length),
            "ramp": float(min(event.ramp, 0.5 * length)),
            "stiffness": float(event.stiffness * np.exp(rng.uniform(lo, hi))),
            "depth": float(event.depth * rng.uniform(*p.depth_scale)),
            "link": str(rng.choice(p.links)) if p.links else event.link,
        }
        events.append(event.model_copy(update=update))
        params.update({f"event{i}_{key}": value for key, value in update.items() if key != "ramp"})
    return events, params


def _draw_model_error(
    scenario: Scenario, rng: np.random.Generator, p: Perturbations
) -> tuple[ModelErrorConfig, dict]:
    """The controller's model error (mass scale, then inertia scale); its parameters."""
    error = scenario.controller.model_error.model_copy(
        update={
            "mass_scale": float(1.0 + rng.uniform(-p.mass_error, p.mass_error)),
            "inertia_scale": float(1.0 + rng.uniform(-p.inertia_error, p.inertia_error)),
        }
    )
    return error, {"mass_scale": error.mass_scale, "inertia_scale": error.inertia_scale}


def _draw_noise(rng: np.random.Generator, p: Perturbations) -> tuple[NoiseConfig | None, dict]:
    """The run's measurement noise with its own seed (None, nothing drawn, without noise)."""
    if not (p.q_std_deg > 0.0 or p.qdot_std_deg_s > 0.0):
        return None, {}
    noise = NoiseConfig(
        q_std_deg=p.q_std_deg,
        qdot_std_deg_s=p.qdot_std_deg_s,
        seed=int(rng.integers(0, 2**31 - 1)),
    )
    return noise, {
        "q_std_deg": p.q_std_deg,
        "qdot_std_deg_s": p.qdot_std_deg_s,
        "noise_seed": noise.seed,
    }


def _draw_offset(
    scenario: Scenario, index: int, rng: np.random.Generator, p: Perturbations, robot
) -> tuple[np.ndarray, np.ndarray]:
    """A reachable trocar offset [m] and the q0 [rad] that reaches it (``IK_ATTEMPTS`` draws)."""
    q0, _ = initial_state(scenario)
    for _ in range(IK_ATTEMPTS):
        offset = _ball(rng, p.trocar_offset_m)
        q = shifted_start(robot, q0, offset)
        if q is not None:
            return offset, q
    raise SweepError(
        f"run {index}: no reachable trocar within {p.trocar_offset_m} m "
        f"in {IK_ATTEMPTS} draws (q0 stays {math.degrees(IK_MARGIN):g} deg inside "
        "the joint limits)"
    )


def _draw_trocar(
    scenario: Scenario, index: int, rng: np.random.Generator, p: Perturbations, robot
) -> tuple[RobotConfig, SceneConfig, list, dict]:
    """The trocar, the Cartesian references and q0 moved together (unchanged, nothing drawn,
    without a trocar or with ``trocar_offset_m`` 0); the offset's parameters [mm]."""
    robot_config, scene, stack = scenario.robot, scenario.scene, scenario.controller.stack
    if scene.trocar is None or not p.trocar_offset_m > 0.0:
        return robot_config, scene, stack, {}
    offset, q = _draw_offset(scenario, index, rng, p, robot)
    scene = scene.model_copy(
        update={"trocar": [float(x) for x in np.asarray(scene.trocar) + offset]}
    )
    robot_config = robot_config.model_copy(update={"q0_deg": [float(x) for x in np.rad2deg(q)]})
    stack = [_shift_task(task, offset) for task in stack]
    params = {
        f"trocar_offset_{axis}_mm": float(1e3 * d) for axis, d in zip("xyz", offset, strict=True)
    }
    return robot_config, scene, stack, params


def _shift_task(task, offset: np.ndarray):
    """A task whose points in W move with the trocar: a Cartesian reference, a fixture."""
    if task.type == "cartesian_impedance":
        return task.model_copy(update={"reference": _shift_reference(task.reference, offset)})
    key = {"plane_fixture": "point", "sphere_fixture": "centre"}.get(task.type)
    if key is None:
        return task
    moved = [float(x) for x in np.asarray(getattr(task, key)) + offset]
    return task.model_copy(update={key: moved})


def _circles(reference) -> list:
    """The circle segments of a reference (itself, or within a sequence)."""
    if reference.type == "circle":
        return [reference]
    return [s for s in getattr(reference, "segments", []) if s.type == "circle"]


def _draw_circles(stack: list, rng: np.random.Generator, p: Perturbations) -> tuple[list, dict]:
    """Each circle of a Cartesian reference with a random radius and phase through its start."""
    params: dict = {}
    out = []
    for task in stack:
        circles = _circles(task.reference) if task.type == "cartesian_impedance" else []
        if not circles:
            out.append(task)
            continue
        replaced = {}
        for k, circle in enumerate(circles):
            radius = circle.radius * rng.uniform(*p.circle_radius_scale)
            phase = rng.uniform(0.0, 360.0)
            e1, e2 = circle_basis(circle.normal)
            a = np.deg2rad(phase)
            centre = circle_start(circle) - radius * (np.cos(a) * e1 + np.sin(a) * e2)
            replaced[id(circle)] = circle.model_copy(
                update={"radius": float(radius), "phase_deg": float(phase),
                        "centre": [float(x) for x in centre]}
            )  # fmt: skip
            params[f"{task.name}_circle{k}_radius_mm"] = float(1e3 * radius)
            params[f"{task.name}_circle{k}_phase_deg"] = float(phase)
        reference = task.reference
        if reference.type == "circle":
            reference = replaced[id(reference)]
        else:
            segments = [replaced.get(id(s), s) for s in reference.segments]
            reference = reference.model_copy(update={"segments": segments})
        out.append(task.model_copy(update={"reference": reference}))
    return out, params


def _draw_real_arm(
    scenario: Scenario, rng: np.random.Generator, p: Perturbations, robot
) -> tuple[LinkConfig, PlantConfig, dict]:
    """The fieldbus and the plant's friction and payload error, each drawn only where its
    range is not zero, in this order: latency, packet loss (fraction, then seed), Coulomb
    friction (per joint), payload error; their parameters."""
    sim = scenario.simulation
    link, plant, params = sim.link, sim.plant, {}
    if p.latency_ms[1] > 0.0:
        lo, hi = latency_periods(p.latency_ms, sim.control_period)
        periods = int(rng.integers(lo, hi + 1))
        link = link.model_copy(update={"command_latency": periods})
        params["command_latency_ms"] = 1e3 * periods * sim.control_period
    if p.packet_loss > 0.0:
        loss = float(rng.uniform(0.0, p.packet_loss))
        seed = int(rng.integers(0, 2**31 - 1))
        link = link.model_copy(update={"packet_loss": loss, "max_burst": p.max_burst, "seed": seed})
        params.update(packet_loss=loss, max_burst=p.max_burst, loss_seed=seed)
    if p.coulomb_friction > 0.0:
        friction = [float(x) for x in rng.uniform(0.0, p.coulomb_friction, robot.nq)]
        plant = plant.model_copy(update={"coulomb_friction": friction})
        params.update({f"coulomb_friction_{name}_nm": f for name, f in
                       zip(robot.joint_names, friction, strict=True)})  # fmt: skip
    if p.payload_error > 0.0:
        nominal = 0.0 if scenario.robot.payload is None else scenario.robot.payload.mass
        error = float(nominal * rng.uniform(-p.payload_error, p.payload_error)) + 0.0
        payload_error = plant.payload_error.model_copy(update={"mass": error})
        plant = plant.model_copy(update={"payload_error": payload_error})
        params["payload_error_kg"] = error
    return link, plant, params


def _draw_elbow(
    robot_config: RobotConfig, rng: np.random.Generator, p: Perturbations, robot
) -> tuple[RobotConfig, dict]:
    """q0 moved along its self-motion to an elbow angle drawn uniformly over the curve's range
    (unchanged, nothing drawn, without ``elbow``); its parameters [deg]."""
    if not p.elbow or robot_config.q0_deg is None:
        return robot_config, {}
    curve = self_motion(robot, np.deg2rad(robot_config.q0_deg))
    lo, hi = curve[0][0], curve[-1][0]
    psi = float(rng.uniform(lo, hi))
    q = posture_at(curve, psi)
    config = robot_config.model_copy(update={"q0_deg": [float(x) for x in np.rad2deg(q)]})
    params = {"elbow_deg": math.degrees(elbow_angle(robot, q)),
              "elbow_min_deg": math.degrees(lo), "elbow_max_deg": math.degrees(hi)}  # fmt: skip
    return config, params


# -- the variants ---------------------------------------------------------------------------
def make_variant(
    scenario: Scenario,
    index: int,
    rng: np.random.Generator,
    perturbations: Perturbations,
    robot,
    source: str = "<sweep>",
) -> Variant:
    """Draw run ``index``'s variant of ``scenario`` from ``rng``; validated like a file."""
    p = perturbations
    if p.links is None:
        p = replace(p, links=robot.collision_links)
    events, params = _draw_events(scenario, rng, p)
    error, error_params = _draw_model_error(scenario, rng, p)
    noise, noise_params = _draw_noise(rng, p)
    robot_config, scene, stack, trocar_params = _draw_trocar(scenario, index, rng, p, robot)
    stack, circle_params = _draw_circles(stack, rng, p)
    link, plant, real_params = _draw_real_arm(scenario, rng, p, robot)
    robot_config, elbow_params = _draw_elbow(robot_config, rng, p, robot)
    params.update({**error_params, **noise_params, **trocar_params, **circle_params,
                   **real_params, **elbow_params})  # fmt: skip
    controller = scenario.controller.model_copy(update={"model_error": error, "stack": stack})
    simulation = scenario.simulation.model_copy(
        update={"noise": noise, "link": link, "plant": plant}
    )
    variant = scenario.model_copy(
        update={
            "name": f"{scenario.name}_run{index}",
            "robot": robot_config,
            "scene": scene,
            "controller": controller,
            "simulation": simulation,
            "events": events,
        }
    )
    # model_copy does not validate: check the variant as if it were a file
    variant = parse_scenario(variant.model_dump(), f"{source} (sweep run {index})")
    return Variant(index, variant, params)


def make_variants(
    scenario: Scenario,
    runs: int,
    seed: int = 0,
    perturbations: Perturbations | None = None,
    source: str = "<sweep>",
) -> list[Variant]:
    """The ``runs`` variants of a sweep; run i draws from ``SeedSequence(seed).spawn(runs)[i]``."""
    if runs < 1:
        raise SweepError(f"--runs must be at least 1, got {runs}")
    if seed < 0:
        raise SweepError(f"--seed must be >= 0, got {seed}")
    perturbations = perturbations or Perturbations()
    robot = build_robot(scenario.robot)
    if perturbations.links is None:
        perturbations = replace(perturbations, links=robot.collision_links)
    latency_periods(perturbations.latency_ms, scenario.simulation.control_period)  # (checked)
    links = perturbations.links or ()
    unknown = [link for link in links if link not in robot.collision_geoms]
    if unknown:
        raise SweepError(
            f"links without collision geometry in the sweep's links: {unknown}; links with "
            f"one: {list(robot.collision_geoms)}"
        )
    children = np.random.SeedSequence(seed).spawn(runs)
    return [
        make_variant(scenario, i, np.random.default_rng(child), perturbations, robot, source)
        for i, child in enumerate(children)
    ]
