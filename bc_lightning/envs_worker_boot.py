"""The entry point of an emulator worker process: ``python -m bc_lightning.envs_worker_boot``.

It exists so that a worker dies with its parent even while it starts up. Importing the emulator,
gymnasium and OpenCV takes seconds, and until the worker's main loop runs, nothing would notice
that the parent was killed: the orphan would linger for that long. So before any of those
imports, this asks the kernel to SIGKILL the process when its parent dies (Linux's
``PR_SET_PDEATHSIG``), and checks that the parent is still the one that started it. Once the
worker has set up, its main loop notices a dead parent by the closed socket, so the death signal
is cleared then: it would otherwise also fire when the parent *thread* that started the worker
ends, which a long-lived env must survive.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys

_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def set_parent_death_signal(sig: int) -> None:
    """Deliver ``sig`` to this process when its parent dies (0 clears it); a no-op off Linux."""
    if not sys.platform.startswith("linux"):
        return
    try:
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, sig, 0, 0, 0)
    except (OSError, AttributeError):  # no libc prctl: the socket still ends the worker, later
        pass


def main(argv: list[str]) -> None:
    """``<socket fd> <buffer fd> <parent pid>``: arm the death signal, then run the worker."""
    sock_fd, buffer_fd, parent = (int(a) for a in argv[1:4])
    set_parent_death_signal(signal.SIGKILL)
    if os.getppid() != parent:  # the parent died before the signal was armed
        os._exit(0)
    import cv2

    from bc_lightning.envs_workers import run_worker

    # An 84x84 resize is far too small to split; OpenCV's own threads would only make the two
    # workers fight over the cores.
    cv2.setNumThreads(1)
    run_worker(sock_fd, buffer_fd, on_ready=lambda: set_parent_death_signal(0))


if __name__ == "__main__":
    main(sys.argv)
