"""Keep pybullet's C-level prints (build banner, "argv[0]=") off stdout: commands end with a key=value line."""

from __future__ import annotations

import contextlib
import os
import sys


def _flush_c_stdout() -> None:
    # The banner sits in C's stdio buffer; flush it while fd 1 still points at /dev/null.
    try:
        import ctypes

        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):  # pragma: no cover - non-POSIX libc
        pass


@contextlib.contextmanager
def c_stdout_silenced():
    """Send what C code prints on fd 1 to /dev/null inside the block (Python's own
    ``sys.stdout`` is flushed first, so nothing of ours is lost)."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), 1)
            try:
                yield
            finally:
                _flush_c_stdout()
    finally:
        os.dup2(saved, 1)
        os.close(saved)


def import_pybullet_quietly() -> None:
    if "pybullet" in sys.modules:
        return
    with c_stdout_silenced():
        import pybullet  # noqa: F401  (prints "pybullet build time: ..." from C)


def quiet_client():
    """A DIRECT ``BulletClient`` without pybullet's "argv[0]=" line on stdout."""
    import pybullet
    from pybullet_utils.bullet_client import BulletClient

    with c_stdout_silenced():
        return BulletClient(connection_mode=pybullet.DIRECT)


import_pybullet_quietly()
