"""The composed MuJoCo model: sizes, names, and a clean 1 s step."""

import zipfile

import mujoco
import numpy as np
import pytest

from mjswarm.scenarios import layout, load_scenario
from mjswarm.sim.model import build_model, initial_data, model_path, model_xml


@pytest.mark.parametrize("n", [1, 3, 50])
@pytest.mark.parametrize("m_obs", [0, 1, 4])
def test_sizes_names_and_clean_step(n, m_obs):
    scenario = layout(n, m_obs, seed=3)
    model = build_model(scenario)
    assert model.nq == model.nv == model.nu == 2 * n
    for kind, count in [
        (mujoco.mjtObj.mjOBJ_BODY, model.nbody),
        (mujoco.mjtObj.mjOBJ_JOINT, model.njnt),
        (mujoco.mjtObj.mjOBJ_GEOM, model.ngeom),
        (mujoco.mjtObj.mjOBJ_ACTUATOR, model.nu),
        (mujoco.mjtObj.mjOBJ_CAMERA, model.ncam),
        (mujoco.mjtObj.mjOBJ_LIGHT, model.nlight),
    ]:
        start = 1 if kind == mujoco.mjtObj.mjOBJ_BODY else 0  # the world body
        for i in range(start, count):
            assert mujoco.mj_id2name(model, kind, i), f"unnamed {kind} {i}"
    for i in range(n):
        assert model.joint(f"robot{i}/x").qposadr[0] == 2 * i
        assert model.actuator(f"robot{i}/fy").id == 2 * i + 1
        assert model.body(f"robot{i}/base").mass[0] == 1.0
    for j in range(m_obs):
        assert model.body(f"obstacle{j}/body")
    assert model.body("target/body")
    data = initial_data(model)
    np.testing.assert_allclose(data.qpos.reshape(n, 2), np.array(scenario.robots.initial))
    data.ctrl[:] = 1.0
    for _ in range(round(1.0 / model.opt.timestep)):
        mujoco.mj_step(model, data)
    assert all(w.number == 0 for w in data.warning), [w.number for w in data.warning]
    # world positions are the joint coordinates: the bodies sit at the origin
    mujoco.mj_forward(model, data)
    for i in range(n):
        np.testing.assert_allclose(
            data.xpos[model.body(f"robot{i}/base").id, :2], data.qpos[2 * i : 2 * i + 2]
        )


def test_offscreen_buffer_fits_1280x720():
    model = build_model(layout(3, 1))
    assert model.vis.global_.offwidth >= 1280 and model.vis.global_.offheight >= 720
    assert {model.camera(i).name for i in range(model.ncam)} >= {"top", "perspective"}


def test_xml_round_trips():
    xml = model_xml(layout(3, 1))
    again = mujoco.MjModel.from_xml_string(xml)
    assert again.nu == 6 and again.nkey == 1


def test_models_found_and_shipped_in_wheel(tmp_path):
    """The MJCF fragments are found, and a built wheel contains them under mjswarm/models."""
    for name in ("arena.xml", "robot.xml", "obstacle.xml", "target.xml", "box.xml"):
        assert mujoco.MjSpec.from_file(model_path(name))
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--quiet",
            "-w",
            str(tmp_path),
            str(root),
        ],
        check=True,
        capture_output=True,
    )
    (wheel,) = tmp_path.glob("mjswarm-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    for name in ("arena.xml", "robot.xml", "obstacle.xml", "target.xml", "box.xml"):
        assert f"mjswarm/models/{name}" in names
    assert "mjswarm/scenarios/paper.toml" in names


# --- the add_* builder against the MjSpec.attach builder it replaced ---------------------------


def attach_spec(scenario):
    """The builder before issue 13 (``MjSpec.attach`` per robot), kept here as the reference."""
    from mjswarm import palette
    from mjswarm.sim.model import KEYFRAME, floor_half_size, point_mass_spec, userdata_size

    arena = mujoco.MjSpec.from_file(model_path("arena.xml"))
    arena.copy_during_attach = True
    arena.option.timestep = scenario.timestep
    floor = arena.geom("floor")  # the floor grown for large swarms (later than the attach builder)
    floor.size[:2] = max(floor.size[0], floor_half_size(scenario))
    robot = point_mass_spec(scenario.plant)  # the same fragment: attach is what differs
    for i in range(scenario.n_robots):
        arena.attach(robot, frame=arena.worldbody.add_frame(), prefix=f"robot{i}/")
        arena.geom(f"robot{i}/shell").rgba = palette.rgba(palette.robot_rgb(i))
    obstacle = mujoco.MjSpec.from_file(model_path("obstacle.xml"))
    for j, ob in enumerate(scenario.obstacles):
        frame = arena.worldbody.add_frame(pos=[*ob.position, 0.0])
        arena.attach(obstacle, frame=frame, prefix=f"obstacle{j}/")
        arena.geom(f"obstacle{j}/post").size[0] = ob.radius
        arena.geom(f"obstacle{j}/region").size[0] = scenario.field.d_lim_obstacle
        arena.geom(f"obstacle{j}/post").rgba = palette.rgba(palette.OBSTACLE)
        arena.geom(f"obstacle{j}/region").rgba = palette.rgba(palette.REGION)
    target = mujoco.MjSpec.from_file(model_path("target.xml"))
    frame = arena.worldbody.add_frame(pos=[*scenario.target.position, 0.0])
    arena.attach(target, frame=frame, prefix="target/")
    for name in ("pad", "pole"):
        arena.geom(f"target/{name}").rgba = palette.rgba(palette.TARGET)
    arena.nuserdata = userdata_size(scenario)
    qpos = np.asarray(scenario.robots.initial, dtype=float).ravel()
    arena.add_key(name=KEYFRAME, qpos=qpos, qvel=np.zeros_like(qpos), ctrl=np.zeros_like(qpos))
    return arena


def model_differences(a: mujoco.MjModel, b: mujoco.MjModel) -> list[str]:
    """Every field of two compiled models that differs: sizes, all arrays (bitwise, NaN equal
    to NaN), the names buffer, and the option / statistic / visual structs."""
    diffs = []

    def compare(x, y, where, depth=0):
        for key in dir(x):
            value = getattr(x, key)
            if key.startswith("_") or callable(value):
                continue
            other = getattr(y, key)
            if isinstance(value, np.ndarray):
                nan = value.dtype.kind in "fc"
                same = value.shape == other.shape and np.array_equal(value, other, equal_nan=nan)
            elif isinstance(value, (int, float, bytes, str)):
                same = value == other
            elif depth < 2 and not isinstance(value, type):  # a nested struct (opt, vis.global_)
                compare(value, other, f"{where}{key}.", depth + 1)
                continue
            else:
                continue
            if not same:
                diffs.append(where + key)

    compare(a, b, "")
    return diffs


def _models(scenario):
    from mjswarm.sim.model import build_spec, compile_spec

    return compile_spec(attach_spec(scenario)), compile_spec(build_spec(scenario))


@pytest.mark.parametrize("name", ["paper", "swarm12", "fig6a_obstacles"])
def test_add_builder_compiles_the_attach_model_bit_for_bit(name):
    from mjswarm.scenarios import load_scenario

    old, new = _models(load_scenario(name))
    assert model_differences(old, new) == []
    # what the comparison covers, spelled out for the fields the engine relies on
    assert new.nbody == old.nbody and new.njnt == old.njnt and new.nu == old.nu
    obj = mujoco.mjtObj
    for kind, count in [(obj.mjOBJ_BODY, new.nbody), (obj.mjOBJ_JOINT, new.njnt),
                        (obj.mjOBJ_GEOM, new.ngeom), (obj.mjOBJ_ACTUATOR, new.nu)]:  # fmt: skip
        names = [mujoco.mj_id2name(new, kind, i) for i in range(count)]
        assert names == [mujoco.mj_id2name(old, kind, i) for i in range(count)]
    for field in ("body_mass", "geom_size", "geom_rgba", "actuator_ctrlrange", "actuator_gear",
                  "qpos0", "key_qpos", "body_pos"):  # fmt: skip
        assert np.array_equal(getattr(new, field), getattr(old, field)), field
    from mjswarm import palette

    want = np.array(palette.rgba(palette.robot_rgb(1)), dtype=np.float32)
    assert np.array_equal(new.geom("robot1/shell").rgba, want)


def test_differences_are_found():
    """The comparison is not vacuous: one changed mass, one changed colour are reported."""
    from mjswarm.scenarios import load_scenario

    old, new = _models(load_scenario("paper"))
    new.body_mass[1] += 1e-15
    new.geom_rgba[-1, 0] = 0.5
    new.opt.timestep *= 2
    assert model_differences(old, new) == ["body_mass", "geom_rgba", "opt.timestep"]


@pytest.mark.parametrize("name", ["paper", "swarm12"])
def test_add_builder_rolls_out_the_attach_trajectory_bitwise(name):
    """200 steps of ``mj_step`` with the same random forces, and 200 steps of the compiled
    closed loop (``mjswarm run``'s engine), give the same qpos on both models, bit for bit."""
    from mjswarm.scenarios import load_scenario, with_changes
    from mjswarm.studies.run import make_simulation

    scenario = load_scenario(name)
    old, new = _models(scenario)
    forces = np.random.default_rng(7).uniform(-20, 20, size=(200, old.nu))  # saturates too
    qpos = []
    for model in (old, new):
        data = initial_data(model)
        rows = []
        for u in forces:
            data.ctrl[:] = u
            mujoco.mj_step(model, data)
            rows.append(data.qpos.copy())
        qpos.append(np.array(rows))
    assert np.array_equal(qpos[0], qpos[1]) and not np.array_equal(qpos[0][0], qpos[0][-1])
    short = with_changes(scenario, ["duration=0.2"])
    runs = [make_simulation(short, model=model).run() for model in (old, new)]
    for key in ("pos", "vel", "v_ref", "u"):
        assert np.array_equal(getattr(runs[0], key), getattr(runs[1], key)), key


def test_add_builder_matches_attach_for_a_large_swarm_with_many_obstacles():
    from swarms import grid_scenario

    old, new = _models(grid_scenario(200, 100, seed=1))  # attach: ~20 s at 1000 robots
    assert new.nbody == 1 + 200 + 100 + 1
    assert model_differences(old, new) == []


RICH_FRAGMENT = """
<mujoco model="arm">
  <default><default class="thin"><geom size="0.01" rgba="1 0 0 1"/></default></default>
  <worldbody>
    <body name="base" pos="0.1 0.2 0.3" euler="10 20 30">
      <joint name="yaw" type="hinge" axis="0 0 1" damping="0.5" range="-90 90"/>
      <geom name="post" type="capsule" fromto="0 0 0 0 0 1" size="0.05"/>
      <site name="tip" pos="0 0 1" size="0.02"/>
      <body name="link" pos="0 0 1" axisangle="1 0 0 45">
        <inertial pos="0 0 0.2" mass="0.3" diaginertia="0.1 0.2 0.3"/>
        <joint name="pitch" type="hinge" axis="0 1 0" armature="0.01"/>
        <geom name="rod" class="thin" type="cylinder" size="0.02 0.4" zaxis="0 1 1"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="m1" joint="yaw" gear="3" ctrlrange="-1 1"/>
    <position name="m2" joint="pitch" kp="50" ctrlrange="-2 2"/>
  </actuator>
</mujoco>
"""


def test_template_replicates_a_richer_fragment_as_attach_does():
    """Nested bodies, euler / axis-angle / zaxis orientations, a fromto capsule, a site, a
    default class, hinge joints and a position servo: add_* copies equal attach copies."""
    from mjswarm.sim.replicate import Template

    offsets = [(0.0, 0.0, 0.0), (1.5, -2.0, 0.0), (3.0, 4.0, 0.5)]
    old, new = (mujoco.MjSpec.from_file(model_path("arena.xml")) for _ in range(2))
    old.copy_during_attach = True
    part = mujoco.MjSpec.from_string(RICH_FRAGMENT)
    template = Template(part)
    for k, offset in enumerate(offsets):
        old.attach(part, frame=old.worldbody.add_frame(pos=list(offset)), prefix=f"a{k}/")
        template.add(new, new.worldbody, f"a{k}/", offset=offset)
    a, b = old.compile(), new.compile()
    assert a.nbody == 1 + 2 * len(offsets) and a.nu == 2 * len(offsets) and a.nsite == 3
    assert model_differences(a, b) == []


@pytest.mark.parametrize(
    "extra",
    ['<worldbody><camera name="c"/></worldbody>', "<sensor><jointpos joint='x'/></sensor>",
     '<worldbody><geom name="g" size="1"/></worldbody>',
     '<actuator><motor name="m" joint="nowhere"/></actuator>'],
)  # fmt: skip
def test_template_refuses_what_it_cannot_copy(extra):
    from mjswarm.sim.replicate import Template

    body = '<worldbody><body name="b"><joint name="x" type="slide"/><geom size="1"/></body>'
    xml = f'<mujoco model="bad">{body}</worldbody>{extra}</mujoco>'
    try:
        spec = mujoco.MjSpec.from_string(xml)
    except ValueError:  # MuJoCo refuses the unknown joint at parse time
        spec = mujoco.MjSpec.from_string(xml.replace('joint="nowhere"', 'joint="x"'))
        spec.actuator("m").target = "nowhere"
    with pytest.raises(ValueError, match="not supported|must drive|world body"):
        Template(spec)


def test_the_floor_holds_every_start_obstacle_and_the_target():
    from mjswarm.sim.model import FLOOR_MARGIN

    assert build_model(load_scenario("paper")).geom_size[0, 0] == 100.0  # the arena's own
    s = load_scenario("swarm1000")
    far = max(abs(c) for p in s.robots.initial for c in p)
    assert build_model(s).geom_size[0, 0] >= far + FLOOR_MARGIN


def test_walls_and_boxes_are_blocks_of_their_true_size_and_turn():
    """A wall and a turned box: MuJoCo's world corners of each block are the scenario's."""
    from mjswarm.output.walls import corners

    s = load_scenario("paper", ["walls=[{start = [20.0, -10.0], end = [26.0, -2.0], "
                                "thickness = 0.5}]", "boxes=[{position = [10.0, -5.0], "
                                "size = [2.0, 1.0], angle = 0.5}]"])  # fmt: skip
    model = build_model(s)
    data = initial_data(model)
    mujoco.mj_forward(model, data)
    for name, shape in zip(("wall0/block", "box0/block"), s.shapes(), strict=True):
        g = model.geom(name)
        assert g.type[0] == mujoco.mjtGeom.mjGEOM_BOX and g.contype[0] == 2  # robots touch it
        half = model.geom_size[g.id]
        local = np.array([[1, -1], [1, 1], [-1, 1], [-1, -1]]) * half[:2]
        rot = data.geom_xmat[g.id].reshape(3, 3)[:2, :2]
        world = data.geom_xpos[g.id][:2] + local @ rot.T
        np.testing.assert_allclose(world, corners(shape), atol=1e-9)
        assert half[2] == 0.5 and abs(data.geom_xpos[g.id][2] - 0.5) < 1e-12  # [m] on the floor
    ends = np.array([[20.0, -10.0], [26.0, -2.0]])
    assert np.isclose(np.linalg.norm(ends[1] - ends[0]), 2 * model.geom_size[model.geom(
        "wall0/block").id][0])  # fmt: skip
