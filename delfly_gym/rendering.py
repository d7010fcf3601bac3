"""Offscreen rendering without a display: pick MuJoCo's OpenGL backend before MuJoCo loads it.

MuJoCo chooses its OpenGL platform from ``MUJOCO_GL`` when ``mujoco`` is first imported; without
a display its default (GLFW) cannot open a context and a frame fails with "an OpenGL platform
library has not been loaded". :func:`select_headless_backend` runs when ``delfly_gym`` is
imported: on Linux, with no ``DISPLAY`` / ``WAYLAND_DISPLAY`` and no ``MUJOCO_GL`` of yours, it
sets ``MUJOCO_GL`` to ``egl`` (GPU or Mesa) if libEGL is found, else ``osmesa`` if libOSMesa is
(software), else leaves it and :func:`check_rendering` says what to install.
"""

from __future__ import annotations

import ctypes.util
import os
import sys

HEADLESS_BACKENDS = (("egl", "EGL"), ("osmesa", "OSMesa"))
_FIX = (
    "install EGL (Debian/Ubuntu: apt install libegl1, or libegl-mesa0 for software rendering) "
    "or OSMesa (apt install libosmesa6), or set MUJOCO_GL to a backend that works here"
)


def has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")) or not sys.platform.startswith("linux")


def select_headless_backend() -> str | None:
    """The backend set in ``MUJOCO_GL`` (None: left as it was, with a display or yours)."""
    if os.environ.get("MUJOCO_GL") or has_display() or "mujoco" in sys.modules:
        return None
    for backend, library in HEADLESS_BACKENDS:
        if ctypes.util.find_library(library):
            os.environ["MUJOCO_GL"] = backend
            if backend == "osmesa":
                os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
            return backend
    return None


def check_rendering() -> None:
    """Raise ``RuntimeError`` naming the fix where no offscreen OpenGL can work."""
    if has_display() or os.environ.get("MUJOCO_GL"):
        return
    found = [backend for backend, library in HEADLESS_BACKENDS if ctypes.util.find_library(library)]
    if found:  # mujoco was imported before delfly_gym could choose: too late for this process
        raise RuntimeError(
            f"rendering without a display needs MUJOCO_GL={found[0]} set before mujoco is imported: "
            f"export MUJOCO_GL={found[0]}, or import delfly_gym before mujoco"
        )
    raise RuntimeError(f"rendering needs OpenGL and this machine has no display, EGL or OSMesa: {_FIX}")
