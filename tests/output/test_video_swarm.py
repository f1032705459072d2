"""The large-swarm video, read back from decoded mp4 frames: the scale bar, trails capped at
``trail`` seconds, robots coloured by their lattice error, proximity edges, the plain floor."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from mjswarm import cli, palette
from mjswarm.output.video import legend, render_video, style
from mjswarm.output.video.render import make_frames
from mjswarm.output.video.trails import check_trail, resolve_trail
from mjswarm.scenarios import load_scenario
from mjswarm.studies.run import run_scenario

sys.path.insert(0, str(Path(__file__).parent))
from test_video import read_frames  # noqa: E402

pytestmark = pytest.mark.render

W, H = 640, 352  # [px]


@pytest.fixture(scope="module")
def paper8():
    """The paper scenario's first 8 s: the robots travel ~10 m from their starts."""
    return run_scenario(load_scenario("paper", ["duration=8"]))


@pytest.fixture(scope="module")
def swarm():
    """swarm100's first 2 s: 100 robots, every one with neighbours within kappa d."""
    return run_scenario(load_scenario("swarm100", ["duration=2"]))


def _panel(result, **kw):
    maker = make_frames([(None, result)], width=W, height=H, fps=30, camera="fixed",
                        antialias=False, speed=4.0, **kw)  # fmt: skip
    return maker, maker.panels[0]


def _last_frame(result, tmp_path, name, **kw):
    path = render_video(result, tmp_path / f"{name}.mp4", width=W, height=H, speed=4.0,
                        workers=1, **kw)  # fmt: skip
    return read_frames(path)[-1].astype(int)


def test_nice_lengths_are_one_two_five_times_a_power_of_ten():
    assert [legend.nice_length(x) for x in (0.3, 1, 1.9, 2, 4.99, 5, 9.9, 12, 55, 210)] == [
        0.2, 1, 1, 2, 2, 5, 5, 10, 50, 200]  # fmt: skip


def test_trail_option_is_checked_in_one_line():
    assert check_trail("full") == np.inf and check_trail("2.5") == 2.5 and check_trail(0) == 0
    assert resolve_trail(None, 3) is None and resolve_trail(None, 100) == 10.0
    for bad in (-1, "soon", True, float("nan")):
        with pytest.raises(ValueError, match="trail must be a number of seconds >= 0"):
            check_trail(bad)
    with pytest.raises(SystemExit):
        cli.main(["run", "--video", "x.mp4", "--trail", "-1"])


def test_scale_bar_is_drawn_at_its_length(paper8, tmp_path):
    """A white bar in the bottom-right box, as long as the bar's metres at the view's scale."""
    _, panel = _panel(paper8)
    length = legend.nice_length(legend.SCALE_FRACTION * W / panel.scale)
    frame = _last_frame(paper8, tmp_path, "bar")
    box = frame[H - 40 :, W - W // 3 :]
    white = (box > 235).all(axis=-1)  # the ink; the floor is ~214
    longest = max(np.diff(np.flatnonzero(np.diff(np.r_[0, row, 0]))).max(initial=0)
                  for row in white.astype(int))  # fmt: skip
    assert abs(longest - length * panel.scale) <= 3, (longest, length * panel.scale)


def test_floor_is_plain(paper8, tmp_path):
    """No checkerboard: the empty floor of the top band is one colour."""
    frame = _last_frame(paper8, tmp_path, "floor")
    band = frame[60:80, W // 2 :].reshape(-1, 3)
    assert band.std(axis=0).max() < 3, band.std(axis=0)


def test_trail_is_capped_at_its_length(paper8, tmp_path):
    """With ``trail=2`` robot 0's path near its start (8 s ago) is gone, while the whole path
    (``trail="full"``) is there; near the robot both show its colour."""
    _, panel = _panel(paper8)
    start, now = panel.path_px[0, 0], panel.robot_px[-1, 0]
    assert np.hypot(*(start - now)) > 40  # far enough apart to tell
    rgb = np.array(palette.robot_rgb(0))

    def near(frame, xy, r=4):
        c, row = int(xy[0]), int(xy[1])
        patch = frame[row - r : row + r + 1, c - r : c + r + 1].reshape(-1, 3)
        return int((np.abs(patch - rgb).max(axis=1) < 60).sum())

    full = _last_frame(paper8, tmp_path, "full", trail="full")
    capped = _last_frame(paper8, tmp_path, "capped", trail=2)
    assert near(full, start) >= 3
    assert near(capped, start) == 0
    recent = panel.path_px[-8, 0]  # 0.25 s of frames before the end, inside the trail
    assert near(capped, recent, r=3) >= 1


def test_swarm_robots_take_their_lattice_error_colour(swarm, tmp_path):
    """Each robot's disc centre shows ``error_rgb`` of its mean edge error (H.264 tolerance)."""
    _, panel = _panel(swarm)
    pts = panel.robot_px[-1]
    look = panel.style.frame(float(panel.times[-1]), pts, panel.scale)
    errors, _, _ = style.robot_errors(swarm.trajectory.pos[-1], 5.0, style.RobotStyle.of(
        swarm.scenario).kappa)  # fmt: skip
    assert np.isfinite(errors).sum() > 80
    frame = _last_frame(swarm, tmp_path, "colours")
    seen = frame[pts[:, 1].astype(int), pts[:, 0].astype(int)]
    want = style.error_rgb(np.nan_to_num(errors)).astype(int)
    want[np.isnan(errors)] = style.LONE
    assert np.array_equal(look.fill, want)
    close = np.abs(seen - want).max(axis=1) < 45  # 3 px discs: H.264 halves their chroma
    assert close.mean() > 0.75, close.mean()
    strong = np.abs(np.nan_to_num(errors)) > 0.6 * style.ERROR_LIMIT
    assert strong.sum() >= 5
    redder = seen[strong, 0] > seen[strong, 2]  # too far: red; too close: blue
    assert (redder == (errors[strong] > 0)).mean() > 0.9


def test_edges_are_drawn_when_asked(swarm, tmp_path):
    """An edge's midpoint shows the edge's colour with ``edges=True`` and the floor without."""
    _, panel = _panel(swarm, edges=True)
    pts = panel.robot_px[-1]
    look = panel.style.frame(float(panel.times[-1]), pts, panel.scale)
    assert len(look.edges) > 100
    mid = (pts[look.edges[:, 0]] + pts[look.edges[:, 1]]) / 2
    gap = np.hypot(*(pts[:, None] - mid[None]).transpose(2, 0, 1)).min(axis=0)
    clear = gap > panel.radius + 3  # midpoints no robot's disc covers
    assert clear.sum() > 20
    col, row = mid[clear, 0].astype(int), mid[clear, 1].astype(int)
    on = _last_frame(swarm, tmp_path, "edges", edges=True)[row, col]
    off = _last_frame(swarm, tmp_path, "no_edges")[row, col]
    floor = np.median(off, axis=0)
    assert (np.abs(on - look.edge_rgb[clear]).max(axis=1) < 60).mean() > 0.8
    assert (np.abs(on - floor).max(axis=1) > 60).mean() > 0.8
