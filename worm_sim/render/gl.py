"""Offscreen OpenGL for MuJoCo without a GPU or a display: EGL, else OSMesa, picked at run time.

MuJoCo picks its GL platform from ``MUJOCO_GL`` once, when ``mujoco`` is first imported, so
:func:`select_backend` must run before that. It tries each backend of :data:`BACKENDS` (or only
the one ``MUJOCO_GL`` names, if set) in a child interpreter, since a backend that fails can
leave the process's OpenGL bindings unusable, keeps the first that makes a context current, and
sets ``MUJOCO_GL`` (and ``PYOPENGL_PLATFORM``) to it. On Debian, EGL on the CPU (Mesa's
llvmpipe) needs ``libegl1 libegl-mesa0 libgl1-mesa-dri`` and OSMesa ``libosmesa6``;
``make test`` installs the EGL ones when missing (``scripts/install-debian-packages.sh``).
"""

from __future__ import annotations

import os
import subprocess
import sys

#: Offscreen backends in the order they are tried (EGL is the faster of the two on llvmpipe).
BACKENDS = ("egl", "osmesa")
PROBE = "import mujoco; c = mujoco.GLContext(8, 8); c.make_current(); c.free()"
PROBE_TIMEOUT_S = 60.0
INSTALL_HINT = ("install EGL (Debian: libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1, which "
                "make test installs) or OSMesa (Debian: libosmesa6)")


class GLUnavailableError(RuntimeError):
    """No offscreen OpenGL backend works on this machine."""


def _probe(backend: str) -> str:
    """'' if ``backend`` makes a GL context current in a fresh interpreter, else why not."""
    env = {**os.environ, "MUJOCO_GL": backend, "PYOPENGL_PLATFORM": backend}
    try:
        done = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True,
                              text=True, timeout=PROBE_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        return f"no context within {PROBE_TIMEOUT_S:g} s"
    if done.returncode == 0:
        return ""
    lines = done.stderr.strip().splitlines()
    return lines[-1] if lines else f"exit status {done.returncode}"


def select_backend() -> str:
    """Set ``MUJOCO_GL`` to the first working offscreen backend and return its name.

    Raises :class:`GLUnavailableError` naming what each backend said, or if ``mujoco`` was
    imported already with no offscreen backend chosen (its platform is then fixed).
    """
    requested = os.environ.get("MUJOCO_GL", "").strip().lower()
    if "mujoco" in sys.modules:
        if requested in BACKENDS:
            return requested
        raise GLUnavailableError(
            "mujoco was imported before an offscreen GL backend was chosen (MUJOCO_GL="
            f"{requested or 'unset'}); set MUJOCO_GL=egl or osmesa before importing it")
    if requested and requested not in BACKENDS:
        raise GLUnavailableError(f"MUJOCO_GL={requested}: not an offscreen backend; use one of "
                                 f"{', '.join(BACKENDS)} (or unset it to pick automatically)")
    reasons = []
    for backend in (requested,) if requested else BACKENDS:
        reason = _probe(backend)
        if not reason:
            os.environ["MUJOCO_GL"] = os.environ["PYOPENGL_PLATFORM"] = backend
            return backend
        reasons.append(f"{backend}: {reason}")
    raise GLUnavailableError("no offscreen OpenGL for MuJoCo (" + "; ".join(reasons) + "); "
                             + INSTALL_HINT + "; or render the 2D side view with --view 2d")
