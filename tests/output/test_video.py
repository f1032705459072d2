"""Tests of the mjswarm.output.video package: frame timing, layout and camera maths without
OpenGL; rendered videos decoded back (frame count, size, content, a robot's pixel track,
labelled tiles); atomic writes on failure; the OpenGL fallback; the ``compare`` CLI."""

import colorsys
import math
import os
import re
import stat
import subprocess
import sys
from pathlib import Path

import imageio_ffmpeg
import numpy as np
import pytest

from mjswarm import cli, palette
from mjswarm.output import video
from mjswarm.output.video import encode, gl, render, scene
from mjswarm.robot import kinds
from mjswarm.scenarios import load_scenario, with_changes
from mjswarm.studies.run import run_scenario

FPS = 30


@pytest.fixture(scope="module")
def run4():
    """The paper scenario, first 4 s (elkilany2020 / pid)."""
    return run_scenario(with_changes(load_scenario("paper"), ["duration=4.0"]))


@pytest.fixture(scope="module")
def quad_runs():
    """The 2 x 2 of fields x controllers, 2 s each except merheb2018/smc (1 s)."""
    runs = []
    for field in ("elkilany2020", "merheb2018"):
        for controller in ("pid", "smc"):
            duration = 1.0 if (field, controller) == ("merheb2018", "smc") else 2.0
            s = with_changes(
                load_scenario("paper"),
                [f"duration={duration}", f"field.kind={field}", f"controller.kind={controller}"],
            )
            runs.append((f"{field} / {controller}", run_scenario(s)))
    return runs


def read_frames(path):
    """Decode a video into ``(F, H, W, 3)`` uint8 with the ffmpeg that imageio-ffmpeg ships.

    Not through imageio's reader: read to the end, its ``read_frames`` leaves ffmpeg's pipes
    open (imageio-ffmpeg issue #61), a ResourceWarning that pytest turns into an error."""
    exe = imageio_ffmpeg.get_ffmpeg_exe()
    info = subprocess.run([exe, "-hide_banner", "-i", str(path)], capture_output=True, text=True)
    size = re.search(r"Video:.*?\b(\d{2,5})x(\d{2,5})\b", info.stderr)
    assert size, info.stderr
    width, height = int(size[1]), int(size[2])
    raw = subprocess.run(
        [exe, "-v", "error", "-i", str(path), "-f", "rawvideo", "-pix_fmt", "rgb24", "-"],
        capture_output=True,
        check=True,
    ).stdout
    return np.frombuffer(raw, np.uint8).reshape(-1, height, width, 3)


def erode(mask):
    """Binary erosion with a 3 x 3 square."""
    out = mask.copy()
    out[1:-1, 1:-1] = np.logical_and.reduce(
        [mask[1 + dy : mask.shape[0] - 1 + dy, 1 + dx : mask.shape[1] - 1 + dx]
         for dy in (-1, 0, 1) for dx in (-1, 0, 1)]
    )  # fmt: skip
    out[[0, -1]] = False
    out[:, [0, -1]] = False
    return out


def robot_blob(frame, i):
    """Centroid (column, row) of robot i's disc: pixels of its palette hue, saturated, after an
    erosion that removes its path (2 px thick at 240 rows; the disc is 7.5 px across)."""
    hsv = np.apply_along_axis(lambda p: colorsys.rgb_to_hsv(*(p / 255.0)), -1, frame)
    hue = colorsys.rgb_to_hsv(*palette.rgba(palette.robot_rgb(i))[:3])[0]
    dh = np.abs((hsv[..., 0] - hue + 0.5) % 1.0 - 0.5)
    mask = erode((dh < 0.03) & (hsv[..., 1] > 0.5) & (hsv[..., 2] > 0.3))
    rows, cols = np.nonzero(mask)
    assert len(rows) >= 4, f"robot {i} not found in the frame"
    return np.array([cols.mean(), rows.mean()])


# --- pure parts --------------------------------------------------------------------------------


def test_frame_times_cover_the_run_inclusive():
    t = video.frame_times(4.0, 30)
    assert len(t) == 121 and abs(len(t) - math.ceil(4.0 * 30)) <= 1
    assert t[0] == 0.0 and t[-1] == pytest.approx(4.0)
    np.testing.assert_allclose(np.diff(t), 1 / 30)
    assert len(video.frame_times(80.0, 30)) == 2401
    assert len(video.frame_times(1.01, 10)) == 11  # 1.0 s is the last whole frame


def test_sample_positions_interpolates_and_holds_the_ends():
    t = np.array([0.0, 1.0, 2.0])
    pos = np.array([[[0.0, 0.0]], [[2.0, 4.0]], [[2.0, 6.0]]])  # (T, N=1, 2)
    got = video.sample_positions(t, pos, np.array([-1.0, 0.25, 1.5, 2.0, 9.0]))
    np.testing.assert_allclose(got[:, 0], [[0, 0], [0.5, 1.0], [2.0, 5.0], [2.0, 6.0], [2.0, 6.0]])


def test_grid_layout_tiles_are_macro_blocks_inside_the_frame():
    assert video.grid_layout(2, 1280, 720) == [(0, 0, 640, 720), (640, 0, 640, 720)]
    tiles = video.grid_layout(4, 1280, 720)
    assert [t[2:] for t in tiles] == [(640, 352)] * 4
    for n in (1, 2, 3, 4):
        for w, h in ((1280, 720), (640, 480), (336, 208)):
            tiles = video.grid_layout(n, w, h)
            assert len(tiles) == n
            masks = np.zeros((h, w), int)
            for x, y, tw, th in tiles:
                assert tw % 16 == 0 and th % 16 == 0
                assert 0 <= x and x + tw <= w and 0 <= y and y + th <= h
                masks[y : y + th, x : x + tw] += 1
            assert masks.max() == 1  # no overlap
    with pytest.raises(ValueError, match="2 to 4 runs, got 5"):
        video.grid_layout(5, 1280, 720)
    with pytest.raises(ValueError, match="too small for 4 tiles"):
        video.grid_layout(4, 160, 112)


def test_following_camera_keeps_every_robot_in_view(run4):
    s, tr = run4.scenario, run4.trajectory
    times = video.frame_times(float(tr.t[-1]), FPS)
    pos = video.sample_positions(tr.t, tr.pos, times)
    w, h = 640, 352
    views = video.camera_views(pos, fps=FPS, aspect=w / h, camera="follow", scenario=s)
    for k in range(len(times)):
        px = video.project_top(views, k, pos[k], w, h)
        assert (px[:, 0] > 8).all() and (px[:, 0] < w - 8).all(), k
        assert (px[:, 1] > 8).all() and (px[:, 1] < h - 8).all(), k
    # smooth: the view moves by a small fraction of itself per frame
    step = np.linalg.norm(np.diff(views.center, axis=0), axis=1)
    assert (step < 0.05 * views.half_height[1:]).all()
    assert (np.abs(np.diff(views.half_height)) < 0.05 * views.half_height[1:]).all()
    # the fixed view holds still and shows every sample and the target
    fixed = video.camera_views(
        pos, fps=FPS, aspect=w / h, camera="fixed", scenario=s, all_pos=tr.pos
    )
    assert np.ptp(fixed.center, axis=0).max() == 0 and np.ptp(fixed.half_height) == 0
    px = video.project_top(
        fixed, 0, np.concatenate([tr.pos.reshape(-1, 2), [s.target.position]]), w, h
    )
    assert (px >= 0).all() and (px[:, 0] <= w).all() and (px[:, 1] <= h).all()


def test_following_camera_keeps_up_with_sudden_fast_motion(run4):
    """One robot sits still, another leaves at 25 m/s (the speed limit) at t = 1 s and stops
    at t = 3 s: smoothing alone would lag behind the start and overshoot the stop."""
    times = np.arange(121) / FPS
    pos = np.zeros((len(times), 2, 2))
    pos[:, 1, 0] = 25.0 * np.clip(times - 1.0, 0.0, 2.0)
    w, h = 320, 240
    views = video.camera_views(pos, fps=FPS, aspect=w / h, camera="follow", scenario=run4.scenario)
    for k in range(len(times)):
        px = video.project_top(views, k, pos[k], w, h)
        assert (px > 4).all() and (px[:, 0] < w - 4).all() and (px[:, 1] < h - 4).all(), k


def test_formation_is_the_triangle_of_side_d_des_around_the_target(run4):
    s = run4.scenario
    circle, triangle = scene.formation_polylines(s, run4.trajectory.pos[-1])
    target = np.asarray(s.target.position)
    np.testing.assert_allclose(np.linalg.norm(circle - target, axis=1), s.target.deploy_distance)
    sides = np.linalg.norm(np.diff(triangle, axis=0), axis=1)
    np.testing.assert_allclose(sides, s.formation.desired_distance)
    np.testing.assert_allclose(triangle[0], triangle[-1])


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"width": 330}, r"width must be a multiple of 16 pixels .* got 330 \(nearest: 336\)"),
        ({"height": 241}, r"height must be a multiple of 16 pixels .* got 241"),
        ({"width": 0}, r"width must be a positive integer"),
        ({"height": 4000}, r"height must be at most 2160"),
        ({"fps": 0}, r"fps must be a positive number"),
        ({"camera": "side"}, r"camera must be one of fixed, follow, perspective, got 'side'"),
        ({"workers": 0}, r"workers must be a whole number of processes >= 1, got 0"),
    ],
)
def test_bad_options_raise_clear_errors_and_write_nothing(run4, tmp_path, kwargs, message):
    out = tmp_path / "v.mp4"
    with pytest.raises(ValueError, match=message):
        video.render_video(run4, out, **kwargs)
    with pytest.raises(ValueError, match=message):
        video.render_comparison([("a", run4), ("b", run4)], out, **kwargs)
    assert list(tmp_path.iterdir()) == []


def test_comparison_rejects_bad_run_lists(run4, tmp_path):
    with pytest.raises(ValueError, match="2 to 4 runs, got 1"):
        video.render_comparison([("a", run4)], tmp_path / "v.mp4")
    with pytest.raises(ValueError, match="2 to 4 runs, got 5"):
        video.render_comparison([("a", run4)] * 5, tmp_path / "v.mp4")
    with pytest.raises(ValueError, match=r"runs\[1\] must be a \(label, RunResult\) pair"):
        video.render_comparison([("a", run4), run4], tmp_path / "v.mp4")


def test_no_opengl_backend_is_a_clear_error(run4, tmp_path, monkeypatch, capsys):
    def no_gl(model, width, height):
        raise gl.GLUnavailable("MUJOCO_GL=egl: Cannot initialize a EGL device display")

    monkeypatch.setattr(gl, "open_renderer", no_gl)
    monkeypatch.setattr(gl, "current_backend", lambda: "egl")
    out = tmp_path / "v.mp4"
    monkeypatch.setattr(gl, "osmesa_available", lambda: False)
    with pytest.raises(RuntimeError, match=r"no OpenGL backend .*EGL device.*libOSMesa is not"):
        video.render_video(run4, out, width=160, height=128)
    assert list(tmp_path.iterdir()) == []

    # OSMesa present, but it fails too: both failures named, the fallback announced
    def osmesa_fails(render, runs, path, options, *, backend):
        assert backend == "osmesa"
        raise gl.GLUnavailable("MUJOCO_GL=osmesa: Failed to create OSMesa GL context.")

    monkeypatch.setattr(gl, "osmesa_available", lambda: True)
    monkeypatch.setattr(gl, "render_in_subprocess", osmesa_fails)
    with pytest.raises(RuntimeError, match=r"EGL device.*OSMesa GL context.*libosmesa6") as e:
        video.render_video(run4, out, width=160, height=128)
    assert "\n" not in str(e.value)
    assert "rendering with MUJOCO_GL=osmesa in a child process" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_fallback_tries_egl_then_osmesa_in_child_processes(run4, tmp_path, monkeypatch):
    """mujoco imported before MUJOCO_GL was set (glfw, no display): EGL is tried in a child,
    then OSMesa."""

    def no_gl(model, width, height):
        raise gl.GLUnavailable("MUJOCO_GL=glfw: no display")

    tried = []

    def child(render, runs, path, options, *, backend):
        tried.append(backend)
        if backend == "egl":
            raise gl.GLUnavailable("MUJOCO_GL=egl: no EGL device")

    monkeypatch.setattr(gl, "open_renderer", no_gl)
    monkeypatch.setattr(gl, "current_backend", lambda: "glfw")
    monkeypatch.setattr(gl, "osmesa_available", lambda: True)
    monkeypatch.setattr(gl, "render_in_subprocess", child)
    assert video.render_video(run4, tmp_path / "v.mp4", width=160, height=128)
    assert tried == ["egl", "osmesa"]


# --- rendered videos ---------------------------------------------------------------------------


@pytest.mark.render
def test_video_decodes_with_the_frames_asked_for(run4, tmp_path):
    out = tmp_path / "run.mp4"
    notes = []
    video.render_video(
        run4, out, width=320, height=240, camera="fixed", progress=lambda f, n: notes.append((f, n))
    )
    frames = read_frames(out)
    duration = float(run4.trajectory.t[-1])
    assert abs(len(frames) - math.ceil(duration * FPS)) <= 1
    assert frames.shape[1:] == (240, 320, 3)
    for k in (0, len(frames) // 2, len(frames) - 1):
        assert frames[k].astype(float).var() > 50.0, f"frame {k} is blank"
    assert notes[-1][0] == 1.0 and "frames/s" in notes[-1][1]
    assert all(b >= a for (a, _), (b, _) in zip(notes, notes[1:], strict=False))
    assert [p for p in tmp_path.iterdir()] == [out]  # no temporary file left
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(out.stat().st_mode) == 0o666 & ~umask  # not the temp file's 0600

    # each robot's disc sits where the camera model projects it, at the first and last frame,
    # so it moved in the direction of the trajectory
    s, tr = run4.scenario, run4.trajectory
    times = video.frame_times(duration, FPS)
    pos = video.sample_positions(tr.t, tr.pos, times)
    views = video.camera_views(
        pos, fps=FPS, aspect=320 / 240, camera="fixed", scenario=s, all_pos=tr.pos[::2]
    )
    for i in range(s.n_robots):
        first = robot_blob(frames[0], i)
        last = robot_blob(frames[-1], i)
        expect_first, expect_last = video.project_top(views, 0, pos[[0, -1], i], 320, 240)
        assert np.linalg.norm(first - expect_first) < 2.0, (i, first, expect_first)
        assert np.linalg.norm(last - expect_last) < 2.0, (i, last, expect_last)
        moved_px = (last - first) * [1, -1]  # image rows grow downwards, y grows upwards
        moved_m = tr.pos[-1, i] - tr.pos[0, i]
        cos = moved_px @ moved_m / np.linalg.norm(moved_px) / np.linalg.norm(moved_m)
        assert cos > 0.98, (i, moved_px, moved_m)


@pytest.mark.render
def test_comparison_has_four_distinct_labelled_tiles(quad_runs, tmp_path):
    out = tmp_path / "cmp.mp4"
    video.render_comparison(quad_runs, out, width=640, height=480, strip=False, workers=1)
    frames = read_frames(out)
    assert abs(len(frames) - math.ceil(2.0 * FPS)) <= 1  # the longest run sets the length
    assert frames.shape[1:] == (480, 640, 3)
    tiles = video.grid_layout(4, 640, 480)
    last = frames[-1].astype(float)
    crops = [last[y : y + h, x : x + w] for x, y, w, h in tiles]
    for a in range(4):
        assert crops[a].var() > 50.0
        for b in range(a + 1, 4):  # one framing: the paths, robots and labels differ
            assert (np.abs(crops[a] - crops[b]).max(axis=-1) > 40).sum() > 100, (a, b)
    # the label box at each tile's top-left: darkened floor with bright text in it
    strips = [c[2:16, 2:150] for c in crops]
    for strip in strips:
        assert np.median(strip) < 130.0  # the dark box
        assert (strip.min(axis=-1) > 200).sum() >= 30  # white text pixels
    for a in range(4):
        for b in range(a + 1, 4):
            assert np.abs(strips[a] - strips[b]).mean() > 1.0  # different labels
    # merheb2018 / smc (1 s) holds its last frame; the others keep moving
    prev = frames[-25].astype(float)  # t = 1.2 s, after merheb2018 / smc ended

    def changed(tile):  # pixels that changed clearly, outside the status box (time changes)
        x, y, w, h = tile
        diff = np.abs(last[y : y + h - 40, x : x + w] - prev[y : y + h - 40, x : x + w])
        return int((diff.max(axis=-1) > 40).sum())

    assert changed(tiles[3]) == 0 and changed(tiles[0]) > 30, (changed(tiles[3]), changed(tiles[0]))


@pytest.mark.render
def test_writer_failure_midway_leaves_no_file(run4, tmp_path, monkeypatch):
    real = encode.open_writer

    class Failing:
        def __init__(self, path, fps):
            self.inner, self.n = real(path, fps), 0

        def append_data(self, frame):
            self.n += 1
            if self.n == 6:
                raise OSError("disk full")
            self.inner.append_data(frame)

        def close(self):
            self.inner.close()

    monkeypatch.setattr(encode, "open_writer", Failing)  # in this process: workers=1
    out = tmp_path / "v.mp4"
    with pytest.raises(RuntimeError, match=r"could not write video .*v\.mp4.*: disk full"):
        video.render_video(run4, out, width=160, height=128, workers=1)
    assert list(tmp_path.iterdir()) == []

    # an older file under the final name is left as it was
    out.write_bytes(b"old video")
    with pytest.raises(RuntimeError, match="disk full"):
        video.render_video(run4, out, width=160, height=128, workers=1)
    assert out.read_bytes() == b"old video"
    assert list(tmp_path.iterdir()) == [out]


@pytest.mark.render
def test_frame_count_mismatch_is_an_error(run4, tmp_path, monkeypatch):
    monkeypatch.setattr(encode, "count_frames", lambda path: 3)
    out = tmp_path / "v.mp4"
    with pytest.raises(RuntimeError, match=r"holds 3 frames, 121 were written"):
        video.render_video(run4, out, width=160, height=128)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.render
def test_child_process_rendering_writes_the_same_video(run4, tmp_path):
    """The fallback path (here with EGL in the child, as OSMesa is not installed here)."""
    out = tmp_path / "child.mp4"
    notes = []
    options = dict(
        width=160,
        height=128,
        fps=10,
        camera="follow",
        progress=lambda f, n: notes.append(f),
        antialias=False,
    )
    gl.render_in_subprocess(render.render_runs, [(None, run4)], str(out), options, backend="egl")
    assert len(read_frames(out)) == 41
    assert notes and notes[-1] == 1.0
    assert list(tmp_path.iterdir()) == [out]  # no temporary file left


@pytest.mark.render
def test_perspective_camera_renders(run4, tmp_path):
    out = tmp_path / "p.mp4"
    video.render_video(run4, out, width=160, height=128, fps=5, camera="perspective")
    frames = read_frames(out)
    assert len(frames) == 21 and frames[-1].astype(float).var() > 50.0


@pytest.mark.render
def test_bench_fps_measures_something():
    fps = video.bench_fps(160, 128, 10)
    assert 0.5 < fps < 10_000


# --- CLI ---------------------------------------------------------------------------------------


def parser():
    return cli.build_parser()


def test_parse_runs_accepts_the_grid_and_rejects_bad_items():
    assert video.parse_runs(video.DEFAULT_RUNS) == [
        ("elkilany2020", "pid"),
        ("elkilany2020", "smc"),
        ("merheb2018", "pid"),
        ("merheb2018", "smc"),
    ]
    assert video.parse_runs(" merheb2018/smc , elkilany2020/pid ") == [
        ("merheb2018", "smc"),
        ("elkilany2020", "pid"),
    ]
    fields = ", ".join(kinds.names("field"))
    allowed = rf"FIELD/CONTROLLER with FIELD in \{{{fields}\}} and CONTROLLER in"
    for bad in ("merheb2018/lqr,elkilany2020/pid", "merheb2018,elkilany2020/pid", "x/pid,y/smc"):
        with pytest.raises(ValueError, match=allowed) as e:
            video.parse_runs(bad)
        assert "\n" not in str(e.value)
    with pytest.raises(ValueError, match="2 to 4 runs"):
        video.parse_runs("merheb2018/pid")
    with pytest.raises(ValueError, match="twice"):
        video.parse_runs("merheb2018/pid,merheb2018/pid")


def test_compare_parser_defaults():
    args = parser().parse_args(["compare", "--out", "cmp.mp4"])
    assert (args.scenario, args.runs, args.width, args.height, args.fps, args.camera) == (
        "paper",
        video.DEFAULT_RUNS,
        1280,
        720,
        30.0,
        "fixed",
    )
    assert not args.no_strip and args.workers is None
    assert args.func is cli._cmd_compare


def test_compare_rejects_bad_sizes_before_simulating(tmp_path):
    args = parser().parse_args(
        ["compare", "--out", str(tmp_path / "c.mp4"), "--width", "1000", "--height", "720"]
    )
    with pytest.raises(ValueError, match="width must be a multiple of 16"):
        args.func(args)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.render
def test_compare_command_writes_a_side_by_side_video(tmp_path, capsys):
    out = tmp_path / "sub" / "cmp.mp4"
    args = parser().parse_args(
        [
            "compare",
            "--runs",
            "elkilany2020/pid,merheb2018/smc",
            "--out",
            str(out),
            "--set",
            "duration=1.0",
            "--width",
            "320",
            "--height",
            "128",
            "--fps",
            "10",
            "--speed",
            "1",
            "--quiet",
        ]
    )
    assert args.func(args) == 0
    frames = read_frames(out)
    assert frames.shape == (11, 128, 320, 3)
    grid = 128 - video.strip_height(128)  # the plot strip under the grid
    left, right = frames[-1, :grid, :160].astype(float), frames[-1, :grid, 160:].astype(float)
    assert (np.abs(left - right).max(axis=-1) > 40).sum() > 30  # labels and robots differ
    assert f"wrote {out}" in capsys.readouterr().err


@pytest.mark.render
def test_playback_speed_sets_the_frames_and_the_duration(run4, tmp_path):
    """At speed 4 the video shows 4 simulated seconds per second: floor(D fps / 4) + 1 frames
    taken at t = 4 k / fps, and it plays for that many frames / fps seconds."""
    import imageio_ffmpeg

    out = tmp_path / "fast.mp4"
    video.render_video(run4, out, width=160, height=128, fps=8, speed=4.0)
    duration = float(run4.trajectory.t[-1])
    n, secs = imageio_ffmpeg.count_frames_and_secs(str(out))
    assert n == int(duration * 8 / 4) + 1
    assert secs == pytest.approx(n / 8, abs=1 / 8)
    np.testing.assert_allclose(video.frame_times(duration, 8, 4.0), np.arange(n) * 0.5)
    with pytest.raises(ValueError, match="speed must be a positive number"):
        video.render_video(run4, tmp_path / "x.mp4", width=160, height=128, speed=0)


# --- fixed framing, markers, strip, workers (issue 15) -----------------------------------------


def test_disc_stamps_many_points_in_one_batch():
    img = np.zeros((40, 60, 3), np.uint8)
    offsets = video.raster.disc_offsets(3.0)
    assert len(offsets) == 29  # lattice points with dx^2 + dy^2 <= 9
    pts = np.array([[10.5, 10.5], [30.5, 20.5], [59.5, 39.5]])  # the last one at a corner
    colors = np.array([[255, 0, 0], [0, 255, 0], [0, 0, 255]], np.uint8)
    video.raster.stamp(img, pts, colors, offsets)
    assert tuple(img[10, 10]) == (255, 0, 0) and tuple(img[20, 30]) == (0, 255, 0)
    assert (img[..., 0] > 0).sum() == 29 and (img[..., 1] > 0).sum() == 29
    assert (img[..., 2] > 0).sum() == 11  # a quarter disc with its two half axes: 4 + 3 + 3 + 1
    assert tuple(img[13, 10]) == (255, 0, 0) and tuple(img[14, 10]) == (0, 0, 0)


def test_fixed_view_frames_every_panel_with_one_scale(quad_runs):
    w, h = 320, 176
    results = [r for _, r in quad_runs]
    views = video.render.shared_view(results, 5, aspect=w / h)
    assert np.ptp(views.center, axis=0).max() == 0 and np.ptp(views.half_height) == 0
    margin = video.camera.FIXED_MARGIN * h
    for r in results:
        s = r.scenario
        pts = [r.trajectory.pos.reshape(-1, 2)]
        for ob in s.obstacles:
            pts.append(video.scene._circle(ob.position, s.field.d_lim_obstacle))
        pts.append(video.scene._circle(s.target.position, s.target.deploy_distance))
        px = video.project_top(views, 0, np.concatenate(pts), w, h)
        assert (px[:, 0] >= 0).all() and (px[:, 0] <= w).all()
        assert (px[:, 1] >= margin - 1).all() and (px[:, 1] <= h - margin + 1).all()


def test_strip_cursor_moves_with_time(quad_runs):
    bar = video.strip.Strip(quad_runs, 640, 96, 2.0)
    assert bar.image.shape == (96, 640, 3)
    x0, x1 = bar.x_of(0.0), bar.x_of(2.0)
    assert 0 < x0 < bar.x_of(1.0) < x1 < 640
    assert bar.x_of(1.0) == pytest.approx((x0 + x1) / 2, abs=1)
    out = np.empty_like(bar.image)
    bar.draw(out, 1.0)
    col = out[bar.rows, bar.x_of(1.0)]
    assert (col == 255).all() and not (bar.image[bar.rows, bar.x_of(1.0)] == 255).all()


def marker_color(frame, xy):
    """Median colour of the 3 x 3 pixels around the point ``xy`` (column, row)."""
    c, r = np.floor(xy).astype(int)
    return np.median(frame[r - 1 : r + 2, c - 1 : c + 2].reshape(-1, 3), axis=0)


@pytest.mark.render
def test_comparison_shows_obstacle_and_target_where_projected(quad_runs, tmp_path):
    """The decoded comparison (2 worker processes, plot strip) lasts ``frames / fps`` with
    ``floor(D fps / speed) + 1`` frames, and in its first and last frame every panel shows the
    obstacle's and the target's colours at their projected positions."""
    out = tmp_path / "comparison.mp4"
    width, height, fps, speed = 640, 400, 10, 2.0
    video.render_comparison(quad_runs, out, width=width, height=height, fps=fps, speed=speed,
                            workers=2)  # fmt: skip
    frames = read_frames(out)
    n, secs = imageio_ffmpeg.count_frames_and_secs(str(out))
    duration = 2.0  # the longest run
    assert len(frames) == n == int(duration * fps / speed) + 1
    assert secs == pytest.approx(n / fps, abs=1.0 / fps)
    grid = height - video.strip_height(height)
    tiles = video.grid_layout(4, width, grid)
    views = video.render.shared_view([r for _, r in quad_runs], n, aspect=tiles[0][2] / grid * 2)
    for frame in (frames[0], frames[-1]):
        for (_, result), (x, y, w, h) in zip(quad_runs, tiles, strict=True):
            s = result.scenario
            for where, rgb in (
                (s.obstacles[0].position, palette.OBSTACLE),
                (s.target.position, palette.TARGET),
            ):
                px = video.project_top(views, 0, np.asarray(where, float), w, h) + [x, y]
                got = marker_color(frame, px)
                assert np.abs(got - rgb).max() < 40, (s.field.kind, where, got, rgb)


@pytest.mark.render
def test_worker_copies_draw_the_frames_of_one_process(quad_runs, tmp_path):
    """A frame maker sent to a worker (pickled) and started mid-video draws exactly the frames
    of the maker that drew every frame before; the 2-worker video decodes to the 1-worker one
    within H.264 noise."""
    import pickle

    opts = dict(width=320, height=240, fps=10, camera="fixed", antialias=False, speed=1.0,
                strip=True)  # fmt: skip
    maker = video.make_frames(quad_runs, **opts)
    every = [maker.frame(k).copy() for k in range(len(maker.times))]
    late = pickle.loads(pickle.dumps(maker))  # as a worker gets it: from the bare background
    for k in range(12, len(maker.times)):
        np.testing.assert_array_equal(late.frame(k), every[k], err_msg=f"frame {k}")
    one, two = tmp_path / "one.mp4", tmp_path / "two.mp4"
    video.render_comparison(quad_runs, one, **{k: v for k, v in opts.items() if k != "antialias"},
                            workers=1)  # fmt: skip
    video.render_comparison(quad_runs, two, **{k: v for k, v in opts.items() if k != "antialias"},
                            workers=2)  # fmt: skip
    a, b = read_frames(one).astype(float), read_frames(two).astype(float)
    assert a.shape == b.shape == (21, 240, 320, 3)
    assert np.abs(a - b).mean() < 1.0
    assert np.abs(a - every).mean() < 6.0  # and both are the raw frames, encoded


def test_bad_camera_on_the_command_line_is_one_line(tmp_path, capsys):
    code = cli.main(["compare", "--out", str(tmp_path / "c.mp4"), "--camera", "side"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and err == (
        "mjswarm: error: camera must be one of fixed, follow, perspective, got 'side'"
    )


@pytest.mark.render
def test_a_failing_worker_is_a_clear_error_and_leaves_no_file(run4, tmp_path):
    maker = video.make_frames([(None, run4)], width=160, height=128, fps=10, camera="fixed",
                              antialias=False, speed=1.0)  # fmt: skip
    maker.panels[0].robot_px = maker.panels[0].robot_px[:30]  # frames 30.. cannot be drawn
    out = tmp_path / "v.mp4"
    with pytest.raises(RuntimeError, match=r"video worker 1 failed: IndexError"):
        video.render.encode_frames(maker, str(out), fps=10, progress=None, workers=2)
    assert list(tmp_path.iterdir()) == []


def test_markers_are_discs_with_a_rim_drawn_in_order():
    img = np.zeros((20, 30, 3), np.uint8)
    fill = np.array([[200, 0, 0], [0, 200, 0]], np.uint8)
    video.raster.stamp_markers(
        img, np.array([[8.5, 10.5], [12.5, 10.5]]), fill, 3.0, 1.2, (9, 9, 9)
    )
    assert tuple(img[10, 6]) == (200, 0, 0)  # robot 0's disc, left of robot 1's rim
    assert tuple(img[10, 12]) == (0, 200, 0) and tuple(img[10, 16]) == (9, 9, 9)  # rim at r 4
    assert tuple(img[10, 8]) == (9, 9, 9)  # the later marker's rim covers the earlier disc
    assert tuple(img[10, 17]) == (0, 0, 0)  # outside


class HookedMaker:
    """A frame maker that calls ``hook(k)`` before drawing frame ``k`` (pickled by reference:
    a worker imports this module through the caller's import path)."""

    def __init__(self, inner, hook):
        self.inner, self.hook = inner, hook

    def frame(self, k):
        self.hook(k)
        return self.inner.frame(k)

    def close(self):
        self.inner.close()


def crash_at_35(k):
    """Die at frame 35 after a line on stderr, as a segfault would."""
    if k == 35:
        os.write(2, b"worker crashed, as a segfault would\n")
        os._exit(7)


def chatter(k):
    """Print on standard output at every frame, as a library might."""
    print(f"frame {k} drawn")
    os.write(1, b"progress of something else 0.5\n")


@pytest.mark.render
def test_a_worker_that_dies_is_named_with_its_last_words_and_leaves_no_file(run4, tmp_path):
    maker = video.make_frames([(None, run4)], width=160, height=128, fps=10, camera="fixed",
                              antialias=False, speed=1.0)  # fmt: skip
    out = tmp_path / "v.mp4"
    pattern = r"video worker 1 died \(exit code 7\): worker crashed, as a segfault would"
    with pytest.raises(RuntimeError, match=pattern):
        video.workers.encode_in_workers(HookedMaker(maker, crash_at_35), str(out), n_frames=41,
                                        fps=10, workers=2, progress=None)  # fmt: skip
    assert list(tmp_path.iterdir()) == []


@pytest.mark.render
def test_a_script_without_a_main_guard_renders_on_two_workers(tmp_path):
    """Workers are new interpreters that never import the calling script: a plain script
    (no ``if __name__ == "__main__"``) gets its video, each worker encoding its own frames."""
    script = tmp_path / "plain.py"
    script.write_text(
        "from mjswarm.output import video\n"
        "from mjswarm.scenarios import load_scenario, with_changes\n"
        "from mjswarm.studies.run import run_scenario\n"
        "run = run_scenario(with_changes(load_scenario('paper'), ['duration=4.0']))\n"
        f"video.render_video(run, {str(tmp_path / 'plain.mp4')!r}, width=160, height=128,\n"
        "                   fps=10, workers=2)\n"
        "print('rendered')\n"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                         env=env, cwd=tmp_path, timeout=300)  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.count("rendered") == 1  # the script ran once, in this process only
    assert encode.count_frames(str(tmp_path / "plain.mp4")) == 41


def test_the_writer_refuses_a_frame_side_off_the_macro_block(tmp_path):
    writer = encode.open_writer(str(tmp_path / "odd.mp4"), 10)
    with pytest.raises(ValueError, match=r"frame sides must be multiples of 16 pixels, got 90x64"):
        writer.append_data(np.zeros((64, 90, 3), np.uint8))
    writer.close()


def test_the_writer_encodes_frames_that_decode_back_in_order(tmp_path):
    """Each frame is copied into the writer's one RGB frame before encoding: frames written
    one after the other from one reused buffer decode back to themselves (H.264 noise aside),
    and the container holds one packet per frame."""
    path = str(tmp_path / "ramp.mp4")
    writer = encode.open_writer(path, 10)
    buffer = np.zeros((64, 96, 3), np.uint8)
    levels = [20 * k + 10 for k in range(12)]
    for level in levels:
        buffer[:] = level  # the same array each time, as GridFrames reuses its canvas
        writer.append_data(buffer)
    writer.close()
    assert encode.count_frames(path) == len(levels)
    means = [frame.mean() for frame in read_frames(path)]
    np.testing.assert_allclose(means, levels, atol=3)


@pytest.mark.parametrize("n_frames, workers, lead", [(601, 2, 24), (41, 2, 24), (100, 3, 0),
                                                     (17, 1, 24), (1000, 4, 24)])  # fmt: skip
def test_frame_ranges_cover_every_frame_once_with_the_first_leading(n_frames, workers, lead):
    ranges = video.workers.frame_ranges(n_frames, workers, lead=lead)
    assert len(ranges) == workers and ranges[0].start == 0 and ranges[-1].stop == n_frames
    assert all(a.stop == b.start for a, b in zip(ranges, ranges[1:], strict=False))  # in order
    first, others = len(ranges[0]), [len(r) for r in ranges[1:]]
    if others:
        assert max(others) - min(others) <= 1
        expected = min(lead, n_frames // (2 * workers))  # at most half a share ahead
        assert abs(first - expected - (n_frames - expected) / workers) <= 1


@pytest.mark.render
def test_output_of_the_drawing_code_does_not_disturb_the_workers_reports(run4, tmp_path):
    maker = video.make_frames([(None, run4)], width=160, height=128, fps=10, camera="fixed",
                              antialias=False, speed=1.0)  # fmt: skip
    out = tmp_path / "v.mp4"
    seen = []
    video.workers.encode_in_workers(HookedMaker(maker, chatter), str(out), n_frames=41, fps=10,
                                    workers=2, progress=lambda f, note: seen.append(f))  # fmt: skip
    assert encode.count_frames(str(out)) == 41
    assert seen == sorted(seen) and seen[-1] == 1.0  # progress only from the reports


@pytest.mark.render
def test_a_worker_that_cannot_start_is_one_clear_error(run4, tmp_path, monkeypatch):
    maker = video.make_frames([(None, run4)], width=160, height=128, fps=10, camera="fixed",
                              antialias=False, speed=1.0)  # fmt: skip
    missing = str(tmp_path / "no-python")
    monkeypatch.setattr(sys, "executable", missing)
    out = tmp_path / "v.mp4"
    with pytest.raises(RuntimeError, match=r"could not start video worker 1 \(.*no-python\): "):
        video.workers.encode_in_workers(maker, str(out), n_frames=41, fps=10, workers=2,
                                        progress=None)  # fmt: skip
    assert not out.exists()


def test_markers_drawn_by_linear_index_match_the_clipped_path(monkeypatch):
    """Discs wholly inside a frame, or a tile of one (a strided view), take one linear index;
    the result is the clipped path's, pixel for pixel, overlaps included."""
    rng = np.random.default_rng(5)
    pts = rng.uniform([8, 8], [152, 88], (300, 2))  # overlapping discs, all inside
    fill = rng.integers(0, 255, (300, 3)).astype(np.uint8)
    fast = np.zeros((112, 208, 3), np.uint8)
    video.raster.stamp_markers(fast[6:102, 16:176], pts, fill, 3.5, 1.2, (9, 9, 9))
    monkeypatch.setattr(video.raster, "_flat_pixels", lambda img: None)
    slow = np.zeros_like(fast)
    video.raster.stamp_markers(slow[6:102, 16:176], pts, fill, 3.5, 1.2, (9, 9, 9))
    np.testing.assert_array_equal(fast, slow)
    assert (fast[:6] == 0).all() and (fast[:, :16] == 0).all()  # nothing outside the tile
    assert len(np.unique(fast.reshape(-1, 3), axis=0)) > 100


def test_the_writer_encodes_through_imageio_with_one_thread_and_the_veryfast_preset(tmp_path):
    """x264 writes its settings into the stream (an SEI text): ``threads=1`` and veryfast's
    ``ref=1 ... subme=2`` (the plugin's defaults give a 720p frame a thread per 1.5 cores, and
    the medium preset: ``ref=3``, ``subme=7``)."""
    import imageio.v3 as iio

    path = str(tmp_path / "settings.mp4")
    writer = encode.open_writer(path, 10)
    assert type(writer._file).__module__ == "imageio.plugins.pyav"
    for level in (0, 128, 255):
        writer.append_data(np.full((720, 1280, 3), level, np.uint8))
    writer.close()
    data = Path(path).read_bytes()
    settings = data[data.index(b"x264 - core") :].split(b"\x00")[0]
    assert b" threads=1 " in settings and b" ref=1 " in settings and b" subme=2 " in settings
    assert iio.improps(path, plugin="pyav").shape == (3, 720, 1280, 3)


def test_failed_robots_are_marked_from_their_failure_on(tmp_path):
    """Robot 1 stops at 1 s: a red ring round its disc from then on, never before, and no red
    ring on the others (issue 25), read back from the decoded mp4."""
    fault = 'faults.listed=[{robot = 1, time = 1.0, mode = "stop"}]'
    result = run_scenario(load_scenario("paper", ["duration=2.0", fault]))
    out = tmp_path / "failed.mp4"
    video.render_video(result, out, width=320, height=240, camera="fixed")
    frames = read_frames(out)
    s, tr = result.scenario, result.trajectory
    times = video.frame_times(float(tr.t[-1]), FPS)
    pos = video.sample_positions(tr.t, tr.pos, times)
    views = video.camera_views(pos, fps=FPS, aspect=320 / 240, camera="fixed", scenario=s,
                               all_pos=tr.pos[::2])  # fmt: skip

    def red_near(frame, xy, reach=8):
        c, r = np.round(xy).astype(int)
        patch = frame[max(r - reach, 0) : r + reach + 1, max(c - reach, 0) : c + reach + 1]
        r, g, b = np.moveaxis(patch.astype(int), -1, 0)  # saturated red (the codec shifts it)
        return int(np.sum((r > 160) & (g < 90) & (b < 90)))

    for k in range(len(frames)):
        px = video.project_top(views, 0, pos[k], 320, 240)
        after = times[k] >= 1.0 - 1e-9  # failed from the step of 1 s on
        assert (red_near(frames[k], px[1]) >= 4) == after, (k, times[k])
        assert red_near(frames[k], px[0]) < 4 and red_near(frames[k], px[2]) < 4, k
