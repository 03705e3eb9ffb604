"""Atomic file writes: every file the tool writes goes through :func:`atomic_open`.

The content is written to a temporary file in the target's own folder (same
file system, so the final rename is atomic), flushed and fsync'ed, then moved
over the target with :func:`os.replace`.  If writing fails or is interrupted
(an exception, ``KeyboardInterrupt``), the temporary file is removed and the
previous file, if any, is left untouched: a reader never sees a truncated file.
Only a hard kill (SIGKILL, power loss) during the write can leave the
temporary file behind: it is named ``.NAME.XXXXXXXX.tmp`` beside the target.
A target that exists and is not a regular file (``/dev/null``, ``/dev/stdout``, a FIFO) is
written into directly, as :func:`open` would: it is a stream, and renaming over it would
replace the device node or pipe with a regular file.

Usage (text, binary, or any writer that takes a file object)::

    with atomic_open("model.json") as fh:            # text, UTF-8
        fh.write(text)
    with atomic_open("model.npz", "wb") as fh:
        np.savez(fh, **arrays)
    atomic_write_text("seg.json", text)
"""

from __future__ import annotations

import os
import stat
import tempfile
from contextlib import contextmanager
from typing import IO, Iterator

__all__ = ["atomic_open", "atomic_write_text", "is_special"]


def _target(path) -> str:
    """The file to replace: a symlink is written through (its target is replaced, the link kept)."""
    path = os.fspath(path)
    return os.path.realpath(path) if os.path.islink(path) else path


def is_special(path) -> bool:
    """True for an existing path (symlinks followed) that is neither a regular file nor a folder: a
    device, FIFO or socket."""
    try:
        mode = os.stat(os.fspath(path)).st_mode
    except OSError:
        return False
    return not stat.S_ISREG(mode) and not stat.S_ISDIR(mode)


def _new_file_mode(target: str) -> int:
    """Permissions of the result: the previous file's, else what ``open(path, "w")`` would give."""
    try:
        return stat.S_IMODE(os.stat(target).st_mode)
    except OSError:
        pass
    umask = os.umask(0)   # reading the umask needs setting it; restored at once
    os.umask(umask)
    return 0o666 & ~umask


def _fsync_dir(folder: str) -> None:
    """Make the rename itself durable (POSIX); silently skipped where folders cannot be opened."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextmanager
def atomic_open(path, mode: str = "w", *, encoding: str | None = "utf-8",
                newline: str | None = None) -> Iterator[IO]:
    """Open a temporary file beside ``path`` for writing; on a clean exit, move it over ``path``.

    ``mode`` is ``"w"`` (text, ``encoding``/``newline`` as for :func:`open`) or ``"wb"``.
    Raises OSError as :func:`open` would (missing folder, no permission).
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_open: mode must be 'w' or 'wb', got {mode!r}")
    kwargs = {} if mode == "wb" else {"encoding": encoding, "newline": newline}
    if is_special(path):
        # a device or FIFO is a stream, not a file to replace: renaming over it would destroy the node
        # (and a FIFO's reader would get nothing), so write into it as ``open`` does (through any
        # symlink: /dev/stdout resolves to a pipe that has no path of its own)
        with open(os.fspath(path), mode, **kwargs) as fh:
            yield fh
        return
    target = _target(path)
    folder = os.path.dirname(os.path.abspath(target))
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{os.path.basename(target)}.", suffix=".tmp")
    try:
        with os.fdopen(fd, mode, **kwargs) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, _new_file_mode(target))
        os.replace(tmp, target)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    _fsync_dir(folder)


def atomic_write_text(path, text: str, *, encoding: str = "utf-8") -> None:
    with atomic_open(path, "w", encoding=encoding) as fh:
        fh.write(text)
