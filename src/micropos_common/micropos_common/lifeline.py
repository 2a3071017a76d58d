"""A node process's life tied to the job that started it: stop signals held through start-up, and a lifeline.

Pure core (os, signal, subprocess, threading; no rclpy), used on both sides:

* The starter (the runner, the tests) starts each node with :func:`spawn`: the child begins life with SIGINT and
  SIGTERM *blocked* (the signal mask is inherited across ``exec``), so a stop asked for at any instant of its
  start-up, before the interpreter has even run a line, waits as a pending signal instead of killing it with
  the default action or raising ``KeyboardInterrupt`` in the middle of an import. The node releases them
  (:func:`release_stop_signals`) once rclpy's handlers are installed, and the pending signal is then handled
  like any later one: the node stops cleanly and exits 0.
* :class:`Lifeline` is a pipe whose write end only the starter holds; every node it starts gets the read end
  (``MICROPOS_LIFELINE_FD`` names it). The kernel closes the write end when the starter's process ends, however
  it ends, SIGKILL included, and the node's :func:`watch` thread then reads end-of-file: the node sends itself
  SIGTERM (a clean stop), and if it is still alive ``grace_s`` later it exits at once; an interval timer armed at
  the same moment ends it by SIGALRM (default action, no Python needed) at ``2 grace_s`` should its interpreter be
  stuck with the GIL held. So no node outlives its job by more than about ``grace_s`` (1.5 s by default), and
  never by more than ``2 grace_s``.

A node started by hand (no ``MICROPOS_LIFELINE_FD``) has no lifeline and lives until it is stopped.
"""

from __future__ import annotations

import contextlib
import os
import signal
import stat
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator

#: the environment variable that gives a node the read end of its starter's lifeline
LIFELINE_ENV = "MICROPOS_LIFELINE_FD"
#: the signals that stop a node cleanly
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def hold_stop_signals() -> None:
    """Block SIGINT and SIGTERM in the calling thread (a signal sent meanwhile stays pending)."""
    signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)


def release_stop_signals() -> None:
    """Unblock SIGINT and SIGTERM in the calling thread; a pending one is delivered now, to the current handlers."""
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)


@contextlib.contextmanager
def stop_signals_held() -> Iterator[None]:
    """Hold SIGINT and SIGTERM in the calling thread for the block, then restore the thread's previous mask."""
    before = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, before)


class Lifeline:
    """The starter's side: a pipe; the starter keeps the write end, each child it spawns gets the read end.

    :meth:`cut` closes both ends (the children see end-of-file and stop); the process's end does the same.
    """

    def __init__(self):
        self._read_fd, self._write_fd = os.pipe()  # both close-on-exec: only spawn() hands the read end on

    @property
    def read_fd(self) -> int:
        return self._read_fd

    def child_env(self, env: dict) -> dict:
        """``env`` plus the variable that names the read end in the child."""
        return {**env, LIFELINE_ENV: str(self._read_fd)}

    @property
    def alive(self) -> bool:
        return self._write_fd >= 0

    def cut(self) -> None:
        for fd in (self._read_fd, self._write_fd):
            if fd >= 0:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self._read_fd = self._write_fd = -1


def spawn(cmd: list[str], *, lifeline: Lifeline | None = None, env: dict | None = None,
          pass_fds: tuple[int, ...] = (), register: Callable[[subprocess.Popen], None] | None = None,
          **popen_kwargs) -> subprocess.Popen:
    """``subprocess.Popen(cmd, ...)`` for a node: stop signals held in the child from its first instruction.

    With ``lifeline`` the child also gets its read end (inherited fd and ``MICROPOS_LIFELINE_FD``). ``env``
    defaults to this process's environment; ``pass_fds`` are further descriptors the child inherits.
    ``register(proc)`` is called while this thread still holds its own stop signals, so a Ctrl-C that arrives
    during the spawn cannot leave a started child unregistered with the caller.
    """
    env = dict(os.environ if env is None else env)
    fds = tuple(pass_fds)
    if lifeline is not None:
        if not lifeline.alive:
            raise RuntimeError("the lifeline was cut: this starter is stopping and starts no more nodes")
        env = lifeline.child_env(env)
        fds = (*fds, lifeline.read_fd)
    with stop_signals_held():
        proc = subprocess.Popen(cmd, env=env, pass_fds=fds, **popen_kwargs)
        if register is not None:
            register(proc)
    return proc


_watching = False


def watch(on_lost: Callable[[], None] | None = None, grace_s: float = 1.5,
          environ: dict | None = None) -> bool:
    """The node's side: watch the lifeline named in the environment, if any, from a daemon thread.

    When the starter is gone (end-of-file on the read end), call ``on_lost`` (default: send SIGTERM to this
    process, the clean stop) and, if the process is still alive ``grace_s`` seconds later, say so on stderr and
    exit with status 0 at once. Returns True if a lifeline is watched (by this call or an earlier one), False if
    there is none (started by hand). The variable is taken out of the environment, so that a process this node
    starts does not read a descriptor number it has not got. Raises ValueError if the variable does not name an
    open pipe.
    """
    global _watching
    if _watching:
        return True
    env = os.environ if environ is None else environ
    text = env.get(LIFELINE_ENV)
    if not text:
        return False
    try:
        fd = int(text)
        is_pipe = stat.S_ISFIFO(os.fstat(fd).st_mode)
    except (ValueError, OSError) as exc:
        raise ValueError(f"{LIFELINE_ENV}={text!r} does not name an open file descriptor") from exc
    if not is_pipe:
        raise ValueError(f"{LIFELINE_ENV}={text!r} names a descriptor that is not a pipe")
    os.set_inheritable(fd, False)  # a process this node starts must not keep its starter's lifeline alive
    env.pop(LIFELINE_ENV, None)
    _watching = True
    stop = on_lost or (lambda: os.kill(os.getpid(), signal.SIGTERM))

    def _wait() -> None:
        while True:
            try:
                if not os.read(fd, 4096):
                    break
            except InterruptedError:
                continue
            except OSError:
                break
        # the backstop needs no interpreter: if the main thread holds the GIL in a call that never returns (a
        # shutdown stuck in C), this thread cannot reach os._exit; SIGALRM's default action ends the process
        signal.setitimer(signal.ITIMER_REAL, 2.0 * grace_s)
        stop()
        time.sleep(grace_s)
        print(f"lifeline: the process that started this node is gone and the node did not stop within "
              f"{grace_s:.1f} s; exiting", file=sys.stderr, flush=True)
        os._exit(0)

    threading.Thread(target=_wait, name="lifeline", daemon=True).start()
    return True


def watch_from_start() -> None:
    """:func:`watch`, called as the first statement of a node's module: the lifeline is watched while the rest of
    the node imports (a second or more under load); a malformed variable is left for ``run()`` to refuse."""
    with contextlib.suppress(ValueError):
        watch()
