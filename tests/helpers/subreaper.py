"""Run a command as a child subreaper, signal it when told, and report what it leaves behind.

    python subreaper.py [group:]SIGNAL WHEN -- COMMAND...

This process makes itself a child subreaper (prctl PR_SET_CHILD_SUBREAPER), so every process the command starts
and orphans is re-parented here rather than to init, and can be seen. It starts COMMAND, waits for ``WHEN``: a
number of seconds, or ``line:TEXT`` (a line of the command's stderr containing TEXT), sends SIGNAL (INT, TERM or
KILL) to it (``group:INT``: to its whole process group, as a terminal's Ctrl-C; the command then starts in a
session of its own), waits for it to exit, then waits up to 10 s for every descendant to be gone and prints one JSON
line: the command's exit status, the seconds from its exit until the last descendant was gone, and the PIDs and
command lines of those still alive at the deadline (which it then kills), and the command's whole stderr.
"""

from __future__ import annotations

import ctypes
import json
import os
import signal
import subprocess
import sys
import threading
import time

import psutil

PR_SET_CHILD_SUBREAPER = 36


def alive_descendants(me: psutil.Process) -> dict[int, dict]:
    """{pid: {pid, cmdline}} of the descendants not yet exited (zombies count as gone; so does one that exits while
    it is looked at)."""
    out = {}
    for c in me.children(recursive=True):
        try:
            if c.status() != psutil.STATUS_ZOMBIE:
                out[c.pid] = {"pid": c.pid, "cmdline": " ".join(c.cmdline())}
        except psutil.NoSuchProcess:
            pass
    return out


def main() -> int:
    group = sys.argv[1].startswith("group:")
    sig = getattr(signal, f"SIG{sys.argv[1].removeprefix('group:')}")
    when = sys.argv[2]
    cmd = sys.argv[sys.argv.index("--") + 1:]
    if ctypes.CDLL(None, use_errno=True).prctl(PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0) != 0:
        raise OSError(ctypes.get_errno(), "prctl(PR_SET_CHILD_SUBREAPER)")
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            stdin=subprocess.DEVNULL, start_new_session=group)
    seen = threading.Event()
    lines: list[str] = []

    def read() -> None:
        for line in proc.stderr:
            lines.append(line)
            if when.startswith("line:") and when[5:] in line:
                seen.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    if when.startswith("line:"):
        seen.wait(120.0)
    else:
        threading.Event().wait(float(when))   # the instant is the input of the trial
    if group:
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            pass        # the whole group has ended already
    else:
        proc.send_signal(sig)
    status = proc.wait(timeout=60)
    exited = time.monotonic()
    reader.join(10.0)   # the whole of its stderr, to its end
    me = psutil.Process()
    deadline = exited + 10.0
    while time.monotonic() < deadline:
        left = alive_descendants(me)
        if not left:
            break
        time.sleep(0.05)
    gone_after = time.monotonic() - exited
    left = alive_descendants(me)
    report = {"status": status, "gone_after_s": gone_after, "left": list(left.values()),
              "saw_line": seen.is_set(), "stderr": "".join(lines)}
    for pid in left:
        try:
            psutil.Process(pid).kill()
        except psutil.NoSuchProcess:
            pass
    print(json.dumps(report), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
