"""Who is writing a bag: an exclusive advisory lock on the MCAP file for as long as a writer has it open.

:func:`lock_for_writing` takes ``flock(LOCK_EX | LOCK_NB)`` on the open file of a :class:`BagWriter`; the kernel
drops it when the writer closes the file or its process ends, however it ends (SIGKILL included), so a lock is
never stale. :func:`writer_pid` asks whether some process holds it, and which: the lock is probed with a
non-blocking shared ``flock`` on a descriptor of our own, and the holder's PID read from ``/proc/locks`` (the
line whose device and inode are the file's). ``bag repair`` refuses a bag that a live recorder is writing.
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path


def _holder_from_proc_locks(path: Path) -> int | None:
    """The PID of the process holding a write flock on ``path`` (None where /proc does not tell).

    ``/proc/locks`` names a file by ``major:minor:inode`` of the device the kernel's superblock gives, which is not
    always ``stat().st_dev`` (overlayfs, btrfs subvolumes): lines are matched on the inode, and a candidate whose
    device differs is confirmed by one of its open descriptors being this very file.
    """
    st = os.stat(path)
    dev = f"{os.major(st.st_dev):02x}:{os.minor(st.st_dev):02x}"
    try:
        lines = Path("/proc/locks").read_text().splitlines()
    except OSError:
        return None
    candidates: list[tuple[int, bool]] = []
    for line in lines:
        words = line.split()
        # "1: FLOCK  ADVISORY  WRITE 12345 08:01:1234567 0 EOF" (blocked waiters carry a "->" word first)
        if "->" in words or len(words) < 6 or words[1] != "FLOCK" or words[3] != "WRITE":
            continue
        where = words[5].rsplit(":", 1)
        if len(where) != 2 or where[1] != str(st.st_ino):
            continue
        try:
            pid = int(words[4])
        except ValueError:
            continue
        if pid > 0:
            candidates.append((pid, where[0] == dev))
    for pid, same_device in candidates:
        if same_device or _has_open(pid, st):
            return pid
    return None


def _has_open(pid: int, st: os.stat_result) -> bool:
    try:
        fds = list(Path(f"/proc/{pid}/fd").iterdir())
    except OSError:
        return False
    for fd in fds:
        try:
            other = fd.stat()
        except OSError:
            continue
        if (other.st_dev, other.st_ino) == (st.st_dev, st.st_ino):
            return True
    return False


def lock_for_writing(file, path: Path) -> None:
    """Take the writer's exclusive lock on ``file`` (an open file object of ``path``); OSError naming the holder."""
    try:
        fcntl.flock(file.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        raise OSError(f"{path} is being written by process {_holder_from_proc_locks(path)}") from None


def writer_pid(path: str | os.PathLike) -> int | None:
    """0 if no process holds the writer's lock on ``path``; else the holder's PID (-1 where it cannot be told)."""
    path = Path(path)
    with open(path, "rb") as probe:
        try:
            fcntl.flock(probe.fileno(), fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            pid = _holder_from_proc_locks(path)
            return pid if pid is not None else -1
        fcntl.flock(probe.fileno(), fcntl.LOCK_UN)
    return 0
