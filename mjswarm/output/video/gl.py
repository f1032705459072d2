"""Off-screen OpenGL for the videos: the backend, the renderer, the lighting, the fallbacks.

``MUJOCO_GL`` names the backend and mujoco reads it only when it is first imported. It is set
in one place: ``import mjswarm`` defaults it to ``egl`` (:mod:`mjswarm`), and that runs before
any mjswarm module imports mujoco; this module only reads it. If the backend cannot create a
context (EGL missing, or mujoco imported with another backend before ``mjswarm``), the video is
rendered in a child process with ``MUJOCO_GL=egl`` (unless that is the backend that failed),
then ``osmesa`` (software); a message says so on stderr. If that fails too, a ``RuntimeError``
names every failure and the packages to install.

Cost on llvmpipe (no GPU): shadows, reflections, skybox, fog and haze are off, and multisample
anti-aliasing is off by default (``antialias=True`` turns it on: 2-3x slower per frame here, for
smoother edges). The off-screen buffer is sized from the request (the model's 1920 x 1088 cap
does not apply).
"""

from __future__ import annotations

import contextlib
import ctypes.util
import os
import sys
from collections.abc import Callable

from mjswarm.output.children import report_channel

OFF_FLAGS = ("mjRND_SHADOW", "mjRND_REFLECTION", "mjRND_SKYBOX", "mjRND_FOG", "mjRND_HAZE")
RenderFn = Callable[..., None]  # render(runs, path, **options), picklable (module level)


class GLUnavailable(RuntimeError):
    """The OpenGL backend could not create a rendering context."""


def current_backend() -> str:
    """The backend mujoco chose at import (it reads ``MUJOCO_GL`` only then)."""
    try:
        from mujoco.rendering.classic import gl_context

        return str(getattr(gl_context, "_MUJOCO_GL", os.environ.get("MUJOCO_GL", ""))) or "glfw"
    except ImportError:
        return os.environ.get("MUJOCO_GL", "") or "glfw"


def open_renderer(model, width: int, height: int):
    """``mujoco.Renderer`` for ``model``, or :class:`GLUnavailable` if no context can be made."""
    import mujoco

    if getattr(mujoco, "Renderer", None) is None:
        raise GLUnavailable("mujoco.Renderer is unavailable (mujoco built without rendering)")
    try:
        return mujoco.Renderer(model, height=height, width=width)
    except Exception as e:  # any backend's failure to make a context (PyOpenGL's NullFunction..)
        message = " ".join(str(e).split()) or type(e).__name__
        raise GLUnavailable(f"MUJOCO_GL={current_backend()}: {message}") from e


def configure(
    model, width: int, height: int, *, fovy: float, antialias: bool, normalise: bool = True
) -> None:
    """Prepare a replay ``model`` for off-screen frames of ``width x height`` [px]: buffer size,
    field of view [deg], multisampling and :func:`normalise_lighting`."""
    model.vis.global_.offwidth = max(width, 1)  # buffer sized from the request
    model.vis.global_.offheight = max(height, 1)
    model.vis.global_.fovy = fovy
    model.vis.quality.offsamples = 4 if antialias else 0
    if normalise:
        normalise_lighting(model)


def plain_floor(model, rgb=None) -> None:
    """Give the replay ``model``'s floor one plain colour (``palette.FLOOR``) instead of the
    arena's checkerboard, which in a video reads as a transparency pattern."""
    from mjswarm import palette

    floor = model.geom("floor").id
    model.geom_matid[floor] = -1
    model.geom_rgba[floor] = palette.rgba(palette.FLOOR if rgb is None else rgb)


def normalise_lighting(model) -> None:
    """Scale the replay model's lights so that an up-facing surface is lit by at most 1.

    The arena's headlight (ambient 0.5, diffuse 0.4) and sun (diffuse 0.7) sum to 1.6, which
    saturates the robots' colours towards cyan, pink and yellow; scaled down, a robot's disc
    shows its :func:`mjswarm.palette.robot_rgb`. (The textured floor looks the same either
    way.)"""
    import numpy as np

    hl = model.vis.headlight
    gain = float(np.max(hl.ambient + hl.diffuse)) if hl.active else 0.0
    for j in range(model.nlight):
        if model.light_active[j]:
            down = max(0.0, -float(model.light_dir[j, 2]))  # sun-like lights face the floor
            gain += float(np.max(model.light_ambient[j] + model.light_diffuse[j] * down))
    if gain > 1.0:
        hl.ambient[:] = hl.ambient / gain
        hl.diffuse[:] = hl.diffuse / gain
        model.light_ambient[:] /= gain
        model.light_diffuse[:] /= gain


def osmesa_available() -> bool:
    return ctypes.util.find_library("OSMesa") is not None


GL_BACKENDS = ("egl", "osmesa", "glfw")  # the values of MUJOCO_GL that mujoco knows


def usable_backends() -> list[str]:
    """The backends whose library (EGL, OSMesa) or display (GLFW) is present here."""
    found = {
        "egl": ctypes.util.find_library("EGL") is not None,
        "osmesa": osmesa_available(),
        "glfw": bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")),
    }
    return [name for name in GL_BACKENDS if found[name]]


def check_backend() -> None:
    """Check, before any work, that the backend ``MUJOCO_GL`` names can exist here: a known
    name, and the library of ``egl`` / ``osmesa`` installed (GLFW without a display falls back
    to EGL in a child process, saying so).

    Raises:
        ValueError: one line naming the backend and the ones that work here.
    """
    name = current_backend()
    missing = {
        "egl": "libEGL is not installed (Debian: libegl1 libegl-mesa0)",
        "osmesa": "libOSMesa is not installed (Debian: libosmesa6)",
    }
    if name in GL_BACKENDS and (name == "glfw" or name in usable_backends()):
        return
    why = missing.get(name, f"unknown backend (mujoco knows {', '.join(GL_BACKENDS)})")
    usable = [b for b in usable_backends() if b != name]
    if usable:
        hint = f"backends that work here: {', '.join(usable)} (set MUJOCO_GL={usable[0]})"
    else:
        hint = "no backend works here: " + no_gl_message([]).split(". ", 1)[1]
    raise ValueError(f"MUJOCO_GL={name}: {why}; {hint}")


def no_gl_message(failures: list[str]) -> str:
    return (
        f"no OpenGL backend can render off-screen ({'; '.join(failures) or 'none found'}). "
        f"Install EGL "
        f"(Debian: libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1) or OSMesa (libosmesa6), and "
        f"set MUJOCO_GL=egl or osmesa before mujoco is first imported"
    )


def render_with_fallback(render: RenderFn, runs, path: str, options: dict) -> None:
    """``render(runs, path, **options)`` in this process; if its OpenGL backend cannot make a
    context, in a child process with ``MUJOCO_GL=egl`` (unless that is the backend that failed),
    then ``osmesa``.

    Raises:
        RuntimeError: No backend works (every failure named).
    """
    try:
        render(runs, path, **options)
        return
    except GLUnavailable as e:
        failures = [str(e)]
    current = current_backend()
    for backend in ("egl", "osmesa"):
        if backend == current:
            continue
        if backend == "osmesa" and not osmesa_available():
            failures.append("MUJOCO_GL=osmesa: libOSMesa is not installed")
            continue
        print(
            f"mjswarm: off-screen OpenGL failed ({failures[-1]}); rendering with "
            f"MUJOCO_GL={backend} in a child process",
            file=sys.stderr,
        )
        try:
            render_in_subprocess(render, runs, path, options, backend=backend)
            return
        except GLUnavailable as e:
            failures.append(str(e))
    raise RuntimeError(no_gl_message(failures))


CHILD = "from mjswarm.output.video.gl import child_main; raise SystemExit(child_main(sys.argv[1]))"


def child_main(job: str) -> int:
    """Entry of the fallback child (an isolated helper; ``MUJOCO_GL`` is set in its
    environment): renders the pickled ``(render, runs, path, options)`` of ``job``, reporting
    ``progress F NOTE``, then ``done``, ``gl MESSAGE`` or ``error NAME: MESSAGE``."""
    import pickle

    report = report_channel()

    def progress(fraction: float, note: str = "") -> None:
        report(f"progress {fraction:.6f} {note}")

    try:
        with open(job, "rb") as f:
            render, runs, path, options = pickle.load(f)
        render(runs, path, **{**options, "progress": progress})
    except GLUnavailable as e:
        report(f"gl {e}")
    except BaseException as e:
        report(f"error {type(e).__name__}: {e}")
    else:
        report("done")
    return 0


def render_in_subprocess(render: RenderFn, runs, path: str, options: dict, *, backend: str) -> None:
    """``render(runs, path, **options)`` in a fresh, isolated interpreter
    (:func:`~mjswarm.output.children.helper_command`) whose ``MUJOCO_GL`` is ``backend``; its
    progress is forwarded to ``options["progress"]``. Its temporary folder is removed on every
    exit path.

    Raises:
        GLUnavailable: The child's backend cannot make a context either.
        OutputError: The temporary folder (``TMPDIR``) cannot take the child's files.
        RuntimeError: The child failed otherwise (its error named).
    """
    import pickle
    import shutil
    import subprocess
    import tempfile

    from mjswarm.output.children import helper_command, helper_env, stop_process
    from mjswarm.output.files import OutputError, os_reason

    child_options = {k: v for k, v in options.items() if k != "progress"}
    progress = options.get("progress")
    try:
        tmp = tempfile.mkdtemp(prefix="mjswarm-gl-")
    except OSError as e:
        raise OutputError(f"cannot make a temporary folder in {tempfile.gettempdir()!r} "
                          f"(TMPDIR): {os_reason(e)}") from None  # fmt: skip
    proc = None
    try:
        job, log_path = os.path.join(tmp, "job.pickle"), os.path.join(tmp, "child.log")
        try:
            with open(job, "wb") as f:
                pickle.dump((render, runs, os.path.abspath(path), child_options), f)
        except OSError as e:
            raise OutputError(f"cannot write the render child's files in {tmp!r} (TMPDIR): "
                              f"{os_reason(e)}") from None  # fmt: skip
        # the child reads MUJOCO_GL when it imports mujoco (PyOpenGL picks its platform from it)
        env = helper_env(MUJOCO_GL=backend, PYOPENGL_PLATFORM=None)
        with open(log_path, "wb") as log:
            proc = subprocess.Popen(helper_command(CHILD, job), stdin=subprocess.DEVNULL,
                                    stdout=subprocess.PIPE, stderr=log, env=env, text=True,
                                    cwd=tmp)  # fmt: skip
        _take_reports(proc, backend, progress, log_path)
    finally:
        stop_process(proc)
        if proc is not None and proc.stdout is not None:
            proc.stdout.close()
        shutil.rmtree(tmp, ignore_errors=True)


def _take_reports(proc, backend: str, progress, log_path: str) -> None:
    """Forward the child's progress until its outcome (raise on a failure)."""
    for line in proc.stdout:
        kind, _, payload = line.rstrip("\n").partition(" ")
        if kind == "done":
            return
        if kind == "gl":
            raise GLUnavailable(payload)
        if kind == "error":
            raise RuntimeError(f"rendering in the {backend} child process failed: {payload}")
        if kind == "progress" and progress is not None:
            fraction, _, note = payload.partition(" ")
            progress(float(fraction), note)
    code = proc.wait()
    tail = ""
    with contextlib.suppress(OSError), open(log_path, errors="replace") as f:
        lines = [x.strip() for x in f.read()[-300:].splitlines() if x.strip()]
        tail = f": {lines[-1]}" if lines else ""
    raise RuntimeError(f"the {backend} render child died (exit code {code}){tail}")
