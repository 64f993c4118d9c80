"""PyBullet's C code prints banners ("pybullet build time", "argv[0]=") on stdout; a `--json` command or
a node must keep stdout clean, so those calls run with the C-level stdout pointed at /dev/null."""
from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from typing import Iterator

_libc = ctypes.CDLL(None)


@contextlib.contextmanager
def quiet_stdout() -> Iterator[None]:
    sys.stdout.flush()
    _libc.fflush(None)
    try:
        saved = os.dup(1)
    except OSError:          # no stdout at all: nothing to protect
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        _libc.fflush(None)   # C buffers go to /dev/null, not to the restored stdout later
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)
