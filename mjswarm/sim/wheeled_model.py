"""The wheeled robot's MJCF fragment (``models/diff_drive.xml``) sized for a scenario's
``diff_drive`` plant, and its keyframe: robot i owns ``qpos[9i:9i+9]`` (free joint: x, y, z,
quaternion; left and right wheel angles), ``qvel[8i:8i+8]`` and ``ctrl[2i:2i+2]`` (the left and
right wheel torques [N m]). Every robot starts at rest, heading along +x.
"""

from __future__ import annotations

import mujoco
import numpy as np

from mjswarm.robot.plants.diff_drive import CHASSIS_HEIGHT, CLEARANCE, DiffDrive

COM_DROP = 0.8  # the chassis's centre of mass lies this many wheel radii below the axle [-]


def robot_spec(plant: DiffDrive, path: str) -> mujoco.MjSpec:
    """The fragment at ``path`` with the plant's sizes, masses, inertias and limits."""
    spec = mujoco.MjSpec.from_file(path)
    big_r, r, b, w = plant.radius, plant.wheel_radius, plant.axle, plant.wheel_width
    m_w, m_c = plant.wheel_mass, plant.mass - 2 * plant.wheel_mass
    half = CHASSIS_HEIGHT * big_r / 2  # the chassis cylinder's half height [m]
    z_shell = -r + CLEARANCE * r + half  # its centre above the axle [m]
    base = spec.body("base")
    base.pos = [0.0, 0.0, r]
    base.mass = m_c
    base.ipos = [0.0, 0.0, -COM_DROP * r]  # low-slung: the wheels, not the casters, carry it
    base.inertia = [m_c * (3 * big_r**2 + (2 * half) ** 2) / 12] * 2 + [m_c * big_r**2 / 2]
    shell = spec.geom("shell")
    shell.size[:2] = [big_r, half]
    shell.pos = [0.0, 0.0, z_shell]
    nose = spec.geom("nose")
    nose.size = [0.45 * big_r, 0.1 * big_r, half * 1.02]
    nose.pos = [0.5 * big_r, 0.0, z_shell]
    caster = 0.5 * r
    for name, sign in (("caster_front", 1.0), ("caster_back", -1.0)):
        g = spec.geom(name)
        g.size[0] = caster
        g.pos = [sign * 0.6 * big_r, 0.0, -r + caster]
    spin, across = m_w * r * r / 2, m_w * (3 * r * r + w * w) / 12
    for side, sign in (("left", 1.0), ("right", -1.0)):
        wheel = spec.body(f"wheel_{side}")
        wheel.pos = [0.0, sign * b / 2, 0.0]
        wheel.mass = m_w
        wheel.inertia = [across, spin, across]
        tyre = spec.geom(f"tyre_{side}")
        tyre.size = [r, r, w / 2]
        tyre.friction[0] = plant.wheel_friction
        spec.actuator(f"motor_{side}").ctrlrange = [-plant.wheel_torque, plant.wheel_torque]
    return spec


def keyframe_qpos(plant: DiffDrive, initial) -> np.ndarray:
    """The keyframe's ``qpos`` (9N,) of robots at ``initial`` (N, 2) [m], at rest on the floor."""
    xy = np.asarray(initial, dtype=float).reshape(-1, 2)
    q = np.zeros((len(xy), 9))
    q[:, :2], q[:, 2], q[:, 3] = xy, plant.wheel_radius, 1.0
    return q.ravel()
