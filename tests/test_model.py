"""The composed MuJoCo model: sizes, names, and a clean 1 s step."""

import zipfile

import mujoco
import numpy as np
import pytest

from mjswarm.scenarios import layout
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
    for name in ("arena.xml", "robot.xml", "obstacle.xml", "target.xml"):
        assert mujoco.MjSpec.from_file(model_path(name))
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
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
    for name in ("arena.xml", "robot.xml", "obstacle.xml", "target.xml"):
        assert f"mjswarm/models/{name}" in names
    assert "mjswarm/scenarios/paper.toml" in names
