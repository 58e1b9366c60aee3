"""Import pybullet without its build banner on stdout (commands end with a key=value line)."""

from __future__ import annotations

import os
import sys


def _flush_c_stdout() -> None:
    # The banner sits in C's stdio buffer; flush it while fd 1 still points at /dev/null.
    try:
        import ctypes

        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):  # pragma: no cover - non-POSIX libc
        pass


def import_pybullet_quietly() -> None:
    if "pybullet" in sys.modules:
        return
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), 1)
            import pybullet  # noqa: F401  (prints "pybullet build time: ..." from C)
            _flush_c_stdout()
    finally:
        os.dup2(saved, 1)
        os.close(saved)


import_pybullet_quietly()
