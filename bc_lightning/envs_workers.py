"""The lockstep env over worker processes, so that emulation uses every core.

:class:`ParallelAtariVecEnv` has the interface of :class:`~bc_lightning.envs.AtariVecEnv` that
:func:`bc_lightning.rollout.rollout` uses (``obs``, ``active``, ``begin``, ``step``, ``close``).
Its slots are split into contiguous blocks, one per worker; each worker runs an ordinary
``AtariVecEnv`` over its block and writes its observations straight into one shared
(n_envs, 4, 84, 84) uint8 buffer, so no frame is pickled. Every trajectory depends on its own
seed only, so the split changes nothing in the results.

Why processes and not threads: the emulator step, the preprocessing and the frame copies hold
the GIL for most of their time, and threads measured no faster than one process.

Why a plain ``python -m bc_lightning.envs_worker_boot`` (which runs :func:`run_worker`) and not
``multiprocessing``: its spawn and forkserver modes re-run the caller's ``__main__`` in every worker, which breaks any user script
without an ``if __name__ == "__main__"`` guard, and fork is unsafe once torch's OpenMP pool or
OpenCV's threads exist. A plain subprocess with a socket and an anonymous shared buffer has neither
problem.

``begin`` does not wait: the worker plays the random phase while the main process starts other
slots, and the next read of ``obs`` or the next ``step`` waits for it.
"""

from __future__ import annotations

import logging
import mmap
import os
import socket
import subprocess
import sys
import tempfile
import traceback
from collections.abc import Callable, Sequence
from multiprocessing.connection import Connection

import numpy as np

from bc_lightning.env_rules import PAPER_RULES, EnvRules
from bc_lightning.envs import FRAME_SHAPE, STACK, AtariVecEnv, StepResult, check_actions
from bc_lightning.games import n_actions

log = logging.getLogger(__name__)


def _shared_dir() -> str | None:
    """RAM-backed /dev/shm where it exists, so the observation buffer never touches a disk."""
    return "/dev/shm" if os.path.isdir("/dev/shm") and os.access("/dev/shm", os.W_OK) else None


def _anonymous_buffer(nbytes: int) -> int:
    """A file descriptor on ``nbytes`` of shared memory that has no name anywhere.

    memfd where the OS has it; otherwise a temporary file unlinked at once. Either way a kill at
    any moment (even while the workers start) leaves nothing behind: the memory goes with the
    last process that holds the descriptor or a mapping of it.
    """
    if hasattr(os, "memfd_create"):
        fd = os.memfd_create("bc_lightning_obs", 0)  # not inheritable; passed to workers explicitly
    else:  # pragma: no cover - macOS
        fd, path = tempfile.mkstemp(prefix="bc_lightning_obs_", dir=_shared_dir())
        os.unlink(path)
    os.ftruncate(fd, nbytes)
    return fd


def _map(fd: int, shape: tuple[int, ...]) -> np.ndarray:
    """The shared buffer as a writable uint8 array of ``shape``."""
    return np.frombuffer(mmap.mmap(fd, int(np.prod(shape))), dtype=np.uint8).reshape(shape)


def _send_quietly(conn: Connection, msg: tuple) -> bool:
    """Send to the parent; False when it has gone away (killed, or interrupted), which is no error."""
    try:
        conn.send(msg)
        return True
    except (OSError, ValueError):
        return False


def run_worker(sock_fd: int, buffer_fd: int, on_ready: Callable[[], None] = lambda: None) -> None:
    """Worker main loop: receive the set-up, then play slots [lo, hi) until told to close.

    ``on_ready`` runs once the emulators are set up (``envs_worker_boot`` disarms its start-up
    death signal there). From then on a parent that dies (SIGKILL, Ctrl-C) shows up here as a
    closed socket: the worker then exits at once and silently, so an orphan never prints into the
    user's log.
    """
    conn = Connection(sock_fd)
    env = None
    try:
        n_total, lo, hi, game, kw = conn.recv()
        full = _map(buffer_fd, (n_total, STACK, *FRAME_SHAPE))
        env = AtariVecEnv(game, hi - lo, EnvRules(**kw), obs_out=full[lo:hi])
        on_ready()
        if not _send_quietly(conn, ("ok", None)):
            return
        while True:
            cmd, arg = conn.recv()
            if cmd == "begin":
                env.begin(*arg)
                reply = ("ok", None)
            elif cmd == "step":
                reply = ("ok", env.step(arg))
            else:  # "close"
                break
            if not _send_quietly(conn, reply):
                break
    except (EOFError, OSError, KeyboardInterrupt):
        pass  # the parent went away: nothing to report to
    except BaseException:  # noqa: BLE001 - report any other failure to the parent, if it still listens
        _send_quietly(conn, ("error", traceback.format_exc()))
    finally:
        if env is not None:
            env.close()


class ParallelAtariVecEnv:
    """``n_envs`` lockstep slots spread over ``workers`` processes. See the module docstring."""

    def __init__(
        self,
        game: str,
        n_envs: int,
        rules: EnvRules = PAPER_RULES,
        *,
        workers: int = 2,
    ) -> None:
        self.rules = rules
        self.game = game
        self.n_envs = n_envs
        self.n_actions = n_actions(game)
        workers = max(1, min(workers, n_envs))
        shape = (n_envs, STACK, *FRAME_SHAPE)
        buffer_fd = _anonymous_buffer(int(np.prod(shape)))
        self.obs = _map(buffer_fd, shape)
        self.active = np.zeros(n_envs, dtype=bool)
        bounds = np.linspace(0, n_envs, workers + 1).round().astype(int)
        self._blocks = [(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]
        self._owner = np.repeat(np.arange(workers), np.diff(bounds))
        kw = rules.as_dict()
        self._conns: list[Connection] = []
        self._procs: list[subprocess.Popen] = []
        self._pending = [0] * workers
        # The workers never run torch; one thread each keeps them off the player's cores.
        env = {**os.environ, "OMP_NUM_THREADS": "1"}
        try:
            for lo, hi in self._blocks:
                ours, theirs = socket.socketpair()
                proc = subprocess.Popen(
                    [sys.executable, "-m", "bc_lightning.envs_worker_boot", str(theirs.fileno()), str(buffer_fd),
                     str(os.getpid())],
                    pass_fds=[theirs.fileno(), buffer_fd], env=env, stdin=subprocess.DEVNULL,
                    # Its own process group: Ctrl-C reaches only the parent, which closes the workers.
                    process_group=0,
                )
                theirs.close()
                conn = Connection(ours.detach())
                conn.send((n_envs, lo, hi, game, kw))
                self._conns.append(conn)
                self._procs.append(proc)
            for w in range(workers):
                self._recv(w)
        except BaseException:
            self.close()
            raise
        finally:
            os.close(buffer_fd)  # the mappings keep the memory alive

    def _died(self, w: int) -> RuntimeError:
        code = self._procs[w].poll()
        self.close()
        return RuntimeError(f"environment worker {w} for {self.game} died (exit code {code}); its unfinished "
                            "episodes are discarded (finished ones are kept, and generation resumes on a rerun).")

    def _send(self, w: int, msg: tuple) -> None:
        try:
            self._conns[w].send(msg)
        except (OSError, ValueError):  # broken pipe or a closed connection
            raise self._died(w) from None

    def _recv(self, w: int):
        try:
            status, payload = self._conns[w].recv()
        except (EOFError, OSError):
            raise self._died(w) from None
        if status == "error":
            self.close()
            raise RuntimeError(f"environment worker {w} for {self.game} failed:\n{payload}")
        return payload

    def _sync(self) -> None:
        for w, n in enumerate(self._pending):
            for _ in range(n):
                self._recv(w)
            self._pending[w] = 0

    def choose(self, slot: int, specs: Sequence) -> int:
        """The pending episodes in their order, as :meth:`AtariVecEnv.choose`."""
        return len(specs) - 1

    def begin(self, i: int, seed: int, n_random: int = 0) -> None:
        """Start a trajectory in slot ``i`` (see :meth:`AtariVecEnv.begin`); returns before it is ready."""
        if seed < 0:
            raise ValueError(f"seeds must be non-negative, got {seed}")
        w = int(self._owner[i])
        self._send(w, ("begin", (i - self._blocks[w][0], seed, n_random)))
        self._pending[w] += 1
        self.active[i] = True

    def wait(self) -> None:
        """Block until every started trajectory is ready, so that :attr:`obs` is current."""
        self._sync()

    def step(self, selected: np.ndarray) -> StepResult:
        """Step every active slot with its selected action, shape (n_envs,) int."""
        selected = np.asarray(selected, dtype=np.int64)
        # Checked here, so that a bad action fails in the caller's process with a plain error.
        check_actions(self.game, self.n_actions, selected, self.active)
        self._sync()
        for w, (lo, hi) in enumerate(self._blocks):
            self._send(w, ("step", selected[lo:hi]))
        parts = [self._recv(w) for w in range(len(self._blocks))]
        fields = StepResult.__dataclass_fields__
        res = StepResult(**{f: np.concatenate([getattr(p, f) for p in parts]) for f in fields})
        self.active &= ~res.done
        return res

    def close(self) -> None:
        for c in self._conns:
            try:
                c.send(("close", None))
                c.close()
            except (OSError, ValueError):
                pass
        for p in self._procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
        self._conns, self._procs = [], []

    def __del__(self) -> None:
        if getattr(self, "_procs", None):
            self.close()


