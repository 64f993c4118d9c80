"""PyBullet's C code prints on the process's file descriptors, past Python's sys.stdout: the banner
"pybullet build time: ..." on stderr at import (bullet3 PR #3192 moved it there from stdout), "argv[0]="
on stdout at connect. A `--json` command, a node's log and a progress line must stay clean, so those calls
run with the C-level stdout and stderr pointed at /dev/null (the fd redirection others use for it:
bullet3 issues #3131, #4308, #4514). Python exceptions still propagate; they are printed after the
descriptors are restored."""
from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from typing import Iterator

_libc = ctypes.CDLL(None)


@contextlib.contextmanager
def quiet_stdout(fds: tuple[int, ...] = (1, 2)) -> Iterator[None]:
    """Silence the C-level file descriptors `fds` (default stdout and stderr; the name predates stderr)."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (AttributeError, ValueError, OSError):
            pass
    _libc.fflush(None)
    saved: list[tuple[int, int]] = []
    for fd in fds:
        try:
            saved.append((fd, os.dup(fd)))
        except OSError:      # no such descriptor: nothing to protect
            pass
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        for fd, _ in saved:
            os.dup2(devnull, fd)
        yield
    finally:
        _libc.fflush(None)   # C buffers go to /dev/null, not to the restored descriptors later
        for fd, copy in saved:
            os.dup2(copy, fd)
            os.close(copy)
        os.close(devnull)
