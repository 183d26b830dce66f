"""Rendering the drum kit: the ``camera="player"`` free camera and a ``mujoco.Renderer`` that falls back to EGL on a
headless Linux box (:class:`~blend_rl.envs.drumkit.env.DrumKitEnv` ``render_mode="rgb_array"``)."""

from __future__ import annotations

import os
import sys

import mujoco
import numpy as np

from blend_rl.envs.drumkit.wam import KitSpec

__all__ = ["PLAYER_CAMERA", "make_renderer", "player_camera"]


def _headless_linux() -> bool:
    return (
        sys.platform.startswith("linux")
        and not os.environ.get("MUJOCO_GL", "").strip()
        and not os.environ.get("DISPLAY")
        and not os.environ.get("WAYLAND_DISPLAY")
    )


#: The free camera of ``camera="player"`` (:func:`player_camera`).
PLAYER_CAMERA = "player"


def player_camera(kit: KitSpec) -> mujoco.MjvCamera:
    """A free camera behind the arm (-x) and to its left, 45 degrees above the pads, aimed between the pads and
    the shoulder: every pad apart from the others and from the arm, the stick tip in view (480x360 frames)."""
    pads = np.array([p.pos for p in kit.pads], dtype=np.float64)
    centre = pads.mean(axis=0)
    spread = float(np.ptp(pads[:, :2], axis=0).max()) if len(pads) > 1 else 0.0
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = (0.75 * centre[0], centre[1], centre[2] + 0.05)
    cam.azimuth, cam.elevation = -45.0, -45.0
    cam.distance = 1.65 + 0.7 * spread  # 1.9 m for the two default pads; wider kits step back
    return cam


def make_renderer(model: mujoco.MjModel, height: int, width: int) -> mujoco.Renderer:
    """``mujoco.Renderer``, falling back to EGL on a headless Linux box where MUJOCO_GL was left unset.

    MuJoCo picks its GL backend when it is first imported (default GLFW, which needs a display). Setting
    ``MUJOCO_GL=egl`` (or ``osmesa``) before that import is the documented way; if nobody did and there is
    no display, the EGL context class is used for this renderer only (MuJoCo's module default is restored
    right after construction).
    """
    if not _headless_linux():
        return mujoco.Renderer(model, height, width)
    from mujoco.rendering.classic import gl_context

    try:
        from mujoco.egl import GLContext as EGLContext
    except (ImportError, OSError, AttributeError):
        return mujoco.Renderer(model, height, width)
    saved = getattr(gl_context, "GLContext", None)
    gl_context.GLContext = EGLContext
    try:
        return mujoco.Renderer(model, height, width)
    finally:
        gl_context.GLContext = saved
