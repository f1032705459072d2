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

import ctypes.util
import os
import sys
from collections.abc import Callable

from mjswarm.environ import environ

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
    except (ImportError, RuntimeError, OSError, AttributeError, mujoco.FatalError) as e:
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


def no_gl_message(failures: list[str]) -> str:
    return (
        f"no OpenGL backend can render off-screen ({'; '.join(failures)}). Install EGL "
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


def _child_main(render: RenderFn, runs, path: str, options: dict, queue) -> None:
    """Entry of the fallback child process (``MUJOCO_GL`` is set in its environment)."""

    def progress(fraction: float, note: str = "") -> None:
        queue.put(("progress", fraction, note))

    try:
        render(runs, path, **{**options, "progress": progress})
    except GLUnavailable as e:
        queue.put(("gl", str(e), ""))
    except BaseException as e:
        queue.put(("error", type(e).__name__, " ".join(str(e).split())))
    else:
        queue.put(("done", 0.0, ""))


def render_in_subprocess(render: RenderFn, runs, path: str, options: dict, *, backend: str) -> None:
    """``render(runs, path, **options)`` in a fresh ``spawn`` process whose ``MUJOCO_GL`` is
    ``backend``; its progress calls are forwarded to ``options["progress"]``.

    Raises:
        GLUnavailable: The child's backend cannot make a context either.
        RuntimeError: The child failed otherwise (its error named).
    """
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    child_options = {k: v for k, v in options.items() if k != "progress"}
    q = ctx.Queue()
    # The child reads MUJOCO_GL when it imports mujoco (PyOpenGL picks its platform from it);
    # the parent's own values are restored once the child has started.
    with environ(MUJOCO_GL=backend, PYOPENGL_PLATFORM=None):
        proc = ctx.Process(
            target=_child_main, args=(render, runs, path, child_options, q), daemon=True
        )
        proc.start()
    kind, a, b = _wait_for_child(proc, q, options.get("progress"))
    if kind == "gl":
        raise GLUnavailable(a)
    if kind == "error":
        raise RuntimeError(f"rendering in the {backend} child process failed: {a}: {b}")


def _wait_for_child(proc, q, progress) -> tuple[str, str, str]:
    """Forward the child's progress until its outcome ``(kind, a, b)``; then reap it."""
    import queue as queue_mod

    try:
        while True:
            try:
                kind, a, b = q.get(timeout=0.5)
            except queue_mod.Empty:
                if not proc.is_alive():
                    return ("error", "ChildProcessError", f"exit code {proc.exitcode}")
                continue
            if kind != "progress":
                return (kind, a, b)
            if progress is not None:
                progress(a, b)
    finally:
        proc.join(timeout=30)
        if proc.is_alive():
            proc.kill()
            proc.join()
        q.close()
