"""Keep pybullet's C-level prints (build banner, "argv[0]=") off stdout and stderr.

Commands end with a key=value line on stdout and report failures as one ``error:`` line on
stderr; the banner (printed on stderr by some pybullet builds, stdout by others) would
break both.
"""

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
def c_stdout_silenced(fds: tuple[int, ...] = (1,)):
    """Send what C code prints on ``fds`` (default: fd 1) to /dev/null inside the block
    (Python's own ``sys.stdout``/``sys.stderr`` are flushed first, so nothing of ours is lost)."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(fd) for fd in fds]
    try:
        with open(os.devnull, "w") as devnull:
            for fd in fds:
                os.dup2(devnull.fileno(), fd)
            try:
                yield
            finally:
                _flush_c_stdout()
    finally:
        for fd, copy in zip(fds, saved):
            os.dup2(copy, fd)
            os.close(copy)


def import_pybullet_quietly() -> None:
    if "pybullet" in sys.modules:
        return
    with c_stdout_silenced((1, 2)):
        import pybullet  # noqa: F401  (prints "pybullet build time: ..." from C)


def quiet_client():
    """A DIRECT ``BulletClient`` without pybullet's "argv[0]=" line on stdout."""
    import pybullet
    from pybullet_utils.bullet_client import BulletClient

    with c_stdout_silenced():
        return BulletClient(connection_mode=pybullet.DIRECT)


import_pybullet_quietly()
