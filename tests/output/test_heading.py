"""A wheeled robot's heading in the outputs: the video's spoke decoded back from the mp4 points
along the trajectory's heading (robots turned by known angles), the rerun recording's heading
arrows read back from the .rrd equal the trajectory's, on both backends; the point mass draws
and logs none."""

import sys
from pathlib import Path

import numpy as np
import pytest

from mjswarm import palette
from mjswarm.output import video
from mjswarm.output.recording import Recording, heading
from mjswarm.output.video import style
from mjswarm.output.video.panels import marker_px
from mjswarm.scenarios import load_scenario
from mjswarm.studies.run import run_scenario

sys.path.insert(0, str(Path(__file__).parent))
from test_recording import expected_steps, read_rrd, temporal  # noqa: E402
from test_video import read_frames  # noqa: E402

FPS, W, H = 30, 1280, 720  # the default size
ANGLES = np.array([0.0, 2.0, -2.5])  # [rad] robots 0, 1, 2 (fills: light mark, dark, light)


@pytest.fixture(scope="module", params=["numba", "numpy"])
def turned(request):
    """1 s of paper_epuck, its recorded headings replaced by the known ``ANGLES``."""
    result = run_scenario(load_scenario("paper_epuck", ["duration=1.0"]), backend=request.param)
    result.trajectory.heading[:] = ANGLES
    return result


def test_the_mark_contrasts_with_every_fill():
    fills = np.array([palette.robot_rgb(i) for i in range(3)] + [[30, 30, 36], [250, 250, 250]])
    marks = style.mark_rgb(fills)
    assert marks.tolist() == [list(style.MARK_LIGHT), list(style.MARK_DARK),
                              list(style.MARK_LIGHT), list(style.MARK_LIGHT),
                              list(style.MARK_DARK)]  # fmt: skip
    luma = lambda c: np.asarray(c, float) @ [0.299, 0.587, 0.114]  # noqa: E731
    assert np.all(np.abs(luma(marks) - luma(fills)) > 90)  # [0-255]


@pytest.mark.render
def test_the_video_draws_a_spoke_along_each_heading(turned, tmp_path):
    out = tmp_path / "epuck.mp4"
    video.render_video(turned, out, width=W, height=H, fps=FPS, camera="fixed")
    frame = read_frames(out)[-1].astype(float)
    s, tr = turned.scenario, turned.trajectory
    times = video.frame_times(float(tr.t[-1]), FPS)
    pos = video.sample_positions(tr.t, tr.pos, times)
    views = video.camera_views(pos, fps=FPS, aspect=W / H, camera="fixed", scenario=s,
                               all_pos=tr.pos[::2])  # fmt: skip
    radius = marker_px(H, s.n_robots)  # 11.25 px (the e-pucks are far smaller on screen)
    rows, cols = np.mgrid[:H, :W]
    marks = style.mark_rgb(style.RobotStyle.of(s).identity).astype(float)
    for i, angle in enumerate(ANGLES):
        cx, cy = video.project_top(views, 0, pos[-1, i], W, H)
        near = np.hypot(cols + 0.5 - cx, rows + 0.5 - cy) <= radius - 1.5  # inside the rim
        mark = near & (np.abs(frame - marks[i]).sum(axis=-1) < 120)
        assert mark.sum() >= 4, f"robot {i}: no heading mark"
        dx, dy = cols[mark].mean() + 0.5 - cx, cy - (rows[mark].mean() + 0.5)  # y grows up
        assert np.hypot(dx, dy) > 0.3 * radius  # off the centre, towards the rim
        error = np.angle(np.exp(1j * (np.arctan2(dy, dx) - angle)))
        # the spoke's pixels (3 px wide) centre about 4.5 px out: half a pixel across it is
        # 6 degrees; measured at most 4.2
        assert abs(error) < np.radians(8), (i, np.degrees(error))


def test_a_point_mass_panel_draws_no_spoke():
    result = run_scenario(load_scenario("paper", ["duration=0.1"]))
    assert result.trajectory.heading is None
    times = video.frame_times(0.1, FPS)
    views = video.camera_views(video.sample_positions(result.trajectory.t, result.trajectory.pos,
                                                      times), fps=FPS, aspect=W / H,
                               camera="fixed", scenario=result.scenario)  # fmt: skip
    panel = video.panels.FixedPanel(result, times, views, width=W, height=H, label=None,
                                    speed=1.0)  # fmt: skip
    assert panel.spoke_px is None


def recorded(result, path):
    with Recording(rrd=str(path)) as rec:
        logger = rec.run_logger("run", result.scenario)
        logger.finish(result)
    return read_rrd(path)


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_the_recording_logs_the_trajectorys_heading(backend, tmp_path):
    result = run_scenario(load_scenario("paper_epuck", ["duration=2.0"]), backend=backend)
    tr, r = result.trajectory, result.scenario.plant.radius
    assert np.ptp(tr.heading, axis=0).max() > 0.1  # [rad] they turned
    chunks = recorded(result, tmp_path / "w.rrd")
    ks = expected_steps(len(tr.t), 10)
    _, k, vectors = temporal(chunks, "/runs/run/arena/heading", "Arrows2D:vectors")
    _, _, origins = temporal(chunks, "/runs/run/arena/heading", "Arrows2D:origins")
    np.testing.assert_array_equal(k, ks)
    vectors = np.asarray(vectors, float)  # (K, N, 2), float32 in the file
    np.testing.assert_allclose(np.arctan2(vectors[..., 1], vectors[..., 0]), tr.heading[ks],
                               atol=1e-6)  # fmt: skip
    np.testing.assert_allclose(np.linalg.norm(vectors, axis=-1), heading.HEADING_LENGTH * r,
                               rtol=1e-6)  # fmt: skip
    np.testing.assert_allclose(np.asarray(origins, float), tr.pos[ks], atol=1e-6)


def test_a_point_mass_recording_logs_no_heading(tmp_path):
    result = run_scenario(load_scenario("paper", ["duration=0.5"]))
    chunks = recorded(result, tmp_path / "p.rrd")
    assert "/runs/run/arena/robots" in chunks
    assert not any("heading" in entity for entity in chunks)
