"""Helpers for tests that signal subprocesses: a process's live children (from /proc) and waiting for
processes to be gone (POSIX with /proc only; tests skip elsewhere)."""

from __future__ import annotations

import os
import time
from pathlib import Path

HAVE_PROC = os.name == "posix" and Path("/proc/self/stat").exists()


def _stat_fields(pid: int) -> list[str] | None:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return stat[stat.rindex(")") + 2:].split()      # fields after "pid (comm)": state, ppid, ...


def children(pid: int) -> list[int]:
    """Live (not zombie) child processes of ``pid``."""
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            fields = _stat_fields(int(entry.name))
            if fields and int(fields[1]) == pid and fields[0] != "Z":
                out.append(int(entry.name))
    return out


def alive(pid: int) -> bool:
    fields = _stat_fields(pid)
    return bool(fields) and fields[0] != "Z"


def wait_for_children(proc, count: int, seconds: float = 60.0) -> list[int]:
    """Wait until the Popen ``proc`` has ``count`` live children; returns their pids."""
    deadline = time.monotonic() + seconds
    while len(children(proc.pid)) < count:
        if proc.poll() is not None:
            raise AssertionError(f"exited with {proc.returncode} before starting its workers: {proc.communicate()}")
        if time.monotonic() > deadline:
            raise AssertionError("the workers never started")
        time.sleep(0.05)
    return children(proc.pid)


def still_alive(pids, seconds: float = 15.0) -> list[int]:
    """Those of ``pids`` still running after waiting up to ``seconds`` for them to exit."""
    deadline = time.monotonic() + seconds
    while any(alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.05)
    return [p for p in pids if alive(p)]
