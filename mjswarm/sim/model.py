"""Compose the MuJoCo model of a scenario from the MJCF fragments in ``models/``.

The arena (``arena.xml``) gets N robots (``robot.xml``, prefixed ``robot{i}/``), M obstacles
(``obstacle.xml``, ``obstacle{j}/``), its walls and boxes (``box.xml``, ``wall{k}/``, ``box{k}/``)
and the target (``target.xml``, ``target/``), each fragment
parsed once and replicated with ``MjSpec.add_*`` (:mod:`mjswarm.sim.replicate`: the model
``MjSpec.attach`` gives, in linear time). Every robot body sits at the origin and its two slide
joints carry its world position, so ``qpos.reshape(N, 2)`` *is* the robots' world positions
(no spawn offset anywhere); the initial positions are the keyframe ``initial``. Joint and
actuator order is robot-major: robot i owns ``qpos[2i:2i+2]``, ``qvel[2i:2i+2]`` and
``ctrl[2i:2i+2]``.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import mujoco
import numpy as np

from mjswarm import palette
from mjswarm.robot import law as robot_law
from mjswarm.robot import onboard
from mjswarm.scenarios.config import Scenario
from mjswarm.sim import wheeled_model
from mjswarm.sim.callbacks import lifted_for_compile
from mjswarm.sim.replicate import Template
from mjswarm.sim.wheels import is_wheeled

KEYFRAME = "initial"


def model_path(name: str) -> str:
    """Path of a bundled MJCF fragment: ``mjswarm/models`` in an installed wheel, the top-level
    ``models/`` when the package is imported from a checkout (the checkout's ``mjswarm/`` then
    shadows the editable install's mapping of ``mjswarm.models``)."""
    try:
        return str(resources.files("mjswarm.models").joinpath(name))
    except ModuleNotFoundError:
        return str(Path(__file__).resolve().parents[2] / "models" / name)


FLOOR_MARGIN = 50.0  # [m] floor drawn beyond the farthest start, obstacle or target


def floor_half_size(scenario: Scenario) -> float:
    """Half the side [m] of a floor square that holds every start, obstacle and the target with
    ``FLOOR_MARGIN`` to spare (the arena's 100 m is kept when it is larger)."""
    pts = [
        *scenario.robots.initial,
        scenario.target.position,
        *(o.position for o in scenario.obstacles),
        *(xy for w in scenario.walls for xy in (w.start, w.end)),
        *(b.position for b in scenario.boxes),
    ]
    return float(np.max(np.abs(np.asarray(pts)))) + FLOOR_MARGIN


def point_mass_spec(plant) -> mujoco.MjSpec:
    """The point mass's robot fragment (``models/robot.xml``) for ``plant``: its mass [kg],
    radius [m] (resting on the floor) and force limit [N] on both slide actuators."""
    robot = mujoco.MjSpec.from_file(model_path("robot.xml"))
    robot.body("base").mass = plant.mass
    robot.geom("shell").size[0] = plant.radius
    robot.body("base").pos[2] = plant.radius
    for name in ("fx", "fy"):
        robot.actuator(name).ctrlrange = [-plant.max_force, plant.max_force]
    return robot


def build_spec(scenario: Scenario) -> mujoco.MjSpec:
    """The uncompiled model of ``scenario``: arena + robots + obstacles + target.

    Each fragment is parsed once, edited for the scenario (mass, radius, force limit, obstacle
    radius) and replicated with ``add_body/add_joint/add_geom/add_actuator``
    (:mod:`mjswarm.sim.replicate`): the model ``MjSpec.attach`` would compose, in linear time
    (0.1 s for 1000 robots instead of ≈20 s)."""
    arena = mujoco.MjSpec.from_file(model_path("arena.xml"))
    arena.option.timestep = scenario.timestep
    floor = arena.geom("floor")  # a plane collides everywhere but is drawn within its size
    floor.size[:2] = max(floor.size[0], floor_half_size(scenario))
    world = arena.worldbody
    # --- the robot fragment of the plant kind (wheels: mjswarm.sim.wheeled_model) ---
    if is_wheeled(scenario.plant):
        robot = wheeled_model.robot_spec(scenario.plant, model_path("diff_drive.xml"))
    else:
        robot = point_mass_spec(scenario.plant)
    robot_template = Template(robot)
    for i in range(scenario.n_robots):
        made = robot_template.add(arena, world, f"robot{i}/")
        made["shell"].rgba = palette.rgba(palette.robot_rgb(i))

    obstacle = mujoco.MjSpec.from_file(model_path("obstacle.xml"))
    obstacle.geom("region").size[0] = scenario.field.d_lim_obstacle
    obstacle.geom("post").rgba = palette.rgba(palette.OBSTACLE)
    obstacle.geom("region").rgba = palette.rgba(palette.REGION)
    obstacle_template = Template(obstacle)
    for j, ob in enumerate(scenario.obstacles):
        made = obstacle_template.add(arena, world, f"obstacle{j}/", offset=[*ob.position, 0.0])
        made["post"].size[0] = ob.radius

    _add_walls(arena, world, scenario)  # walls and boxes (h8-walls)

    target = mujoco.MjSpec.from_file(model_path("target.xml"))
    for name in ("pad", "pole"):
        target.geom(name).rgba = palette.rgba(palette.TARGET)
    Template(target).add(arena, world, "target/", offset=[*scenario.target.position, 0.0])

    arena.nuserdata = userdata_size(scenario)
    qpos = np.asarray(scenario.robots.initial, dtype=float).ravel()
    qvel, ctrl = np.zeros_like(qpos), np.zeros_like(qpos)
    if is_wheeled(scenario.plant):  # free joint + two wheel angles per robot
        qpos = wheeled_model.keyframe_qpos(scenario.plant, scenario.robots.initial)
        qvel = np.zeros(8 * scenario.n_robots)
    arena.add_key(name=KEYFRAME, qpos=qpos, qvel=qvel, ctrl=ctrl)
    return arena


def _add_walls(arena: mujoco.MjSpec, world, scenario: Scenario) -> None:
    """Add every wall and box as a solid block of its true size, turned about z."""
    block = mujoco.MjSpec.from_file(model_path("box.xml"))
    block.geom("block").rgba = palette.rgba(palette.OBSTACLE)
    template = Template(block)
    named = [(f"wall{k}/", w.shape()) for k, w in enumerate(scenario.walls)]
    named += [(f"box{k}/", b.shape()) for k, b in enumerate(scenario.boxes)]
    for prefix, (cx, cy, c, s, hx, hy) in named:
        made = template.add(arena, world, prefix, offset=[cx, cy, 0.0])
        half = np.arctan2(s, c) / 2  # the body's turn about z, as a quaternion
        made["body"].quat = [np.cos(half), 0.0, 0.0, np.sin(half)]
        made["block"].size[:2] = hx, hy


def userdata_size(scenario: Scenario) -> int:
    """The ``userdata`` words the compiled callbacks need for ``scenario`` (the world's memory
    of :mod:`mjswarm.robot.onboard`); 0 for kinds without compiled kernels."""
    if not robot_law.compiled(scenario.field, scenario.controller):
        return 0
    return onboard.size(robot_law.Law.of(scenario), scenario.n_robots)


def build_model(scenario: Scenario) -> mujoco.MjModel:
    """Compile the model of ``scenario``.

    MuJoCo cannot compile while a Python callback is installed, so any installed callbacks are
    lifted for the compile and put back afterwards."""
    return compile_spec(build_spec(scenario))


def compile_spec(spec: mujoco.MjSpec) -> mujoco.MjModel:
    """``spec.compile()`` with MuJoCo's global callbacks lifted for its duration."""
    with lifted_for_compile():
        return spec.compile()


def model_xml(scenario: Scenario) -> str:
    """The composed MJCF of ``scenario`` as XML text."""
    spec = build_spec(scenario)
    compile_spec(spec)
    return spec.to_xml()


def initial_data(model: mujoco.MjModel) -> mujoco.MjData:
    """A fresh ``MjData`` at the scenario's initial positions, at rest."""
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key(KEYFRAME).id)
    return data


def describe_model(scenario: Scenario) -> str:
    """``mjswarm model``: the counts, sizes, bodies and actuators of the scenario's model."""
    m = build_model(scenario)

    def names(kind, count):
        return [mujoco.mj_id2name(m, kind, i) for i in range(count)]

    return "\n".join(
        [
            f"robots {scenario.n_robots}, obstacles {len(scenario.obstacles)}"
            + (
                f", walls {len(scenario.walls)}, boxes {len(scenario.boxes)}"
                if scenario.walls or scenario.boxes
                else ""
            ),
            f"nq {m.nq}  nv {m.nv}  nu {m.nu}  timestep {m.opt.timestep} s",
            "bodies: " + ", ".join(names(mujoco.mjtObj.mjOBJ_BODY, m.nbody)),
            "actuators: " + ", ".join(names(mujoco.mjtObj.mjOBJ_ACTUATOR, m.nu)),
        ]
    )
