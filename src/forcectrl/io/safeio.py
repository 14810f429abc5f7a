"""Reading files the tool did not write: regular files only, with a bounded read.

Every file ``forcectrl`` and ``modelgen`` read from a place a user controls (specs, URDFs,
scenarios, manifests, output-folder markers, cache records, logs, files hashed for
integrity) is opened through :func:`open_regular`: the file is opened without blocking
(``O_NONBLOCK``, so a FIFO never waits for a writer), checked to be a regular file on the
open descriptor (no race between the check and the read: a FIFO, a device such as
``/dev/zero`` or a folder is refused, also behind a symbolic link) and then read in blocks
up to a stated limit.

Examples
--------
>>> import os, tempfile, pathlib
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> _ = (d / "a.txt").write_bytes(b"hello")
>>> read_bounded(d / "a.txt", 10)
b'hello'
>>> os.mkfifo(d / "pipe")
>>> try:
...     read_bounded(d / "pipe", 10)
... except FileRefused as exc:
...     print(exc.strerror)
not a regular file (a FIFO)
"""

from __future__ import annotations

import errno
import fcntl
import hashlib
import os
import stat
from pathlib import Path
from typing import BinaryIO

from forcectrl.io.errors import InputError

__all__ = ["FileRefused", "file_sha256", "open_regular", "read_bounded"]

_BLOCK = 1 << 20


class FileRefused(OSError, InputError):
    """A file that is not a regular file, or is larger than the caller reads.

    An :class:`OSError`, so every caller that already turns an unreadable file into a
    message does the same for these; ``strerror`` says why.
    """


def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"),
                       (stat.S_ISDIR, "a folder")):
        if test(mode):
            return name
    return "not a file"


def open_regular(path: str | os.PathLike) -> BinaryIO:
    """Open ``path`` for reading in binary mode if it is a regular file.

    Raises
    ------
    FileRefused
        If it is a FIFO, a device, a socket or a folder (also behind a link).
    OSError
        If it cannot be opened (missing, no permission, ...).
    """
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0) \
        | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags)
    except IsADirectoryError:
        raise FileRefused(errno.EISDIR, "not a regular file (a folder)", str(path)) from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise FileRefused(errno.EINVAL, f"not a regular file ({_kind(st.st_mode)})",
                              str(path))
        fl = fcntl.fcntl(fd, fcntl.F_GETFL)
        fcntl.fcntl(fd, fcntl.F_SETFL, fl & ~getattr(os, "O_NONBLOCK", 0))
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def read_bounded(path: str | os.PathLike, limit: int) -> bytes:
    """The bytes of the regular file ``path``, of at most ``limit`` bytes.

    Raises
    ------
    FileRefused
        If it is not a regular file, or is larger than ``limit``.
    OSError
        If it cannot be read.
    """
    with open_regular(path) as fh:
        data = fh.read(limit + 1)
    if len(data) > limit:
        raise FileRefused(errno.EFBIG, f"the file is larger than {limit} bytes", str(path))
    return data


def file_sha256(path: str | os.PathLike) -> str:
    """sha256 (hex) of a regular file's bytes, read in 1 MiB blocks.

    Raises
    ------
    FileRefused
        If ``path`` is not a regular file (a FIFO never blocks the caller).
    OSError
        If it cannot be read.
    """
    h = hashlib.sha256()
    with open_regular(Path(path)) as fh:
        for block in iter(lambda: fh.read(_BLOCK), b""):
            h.update(block)
    return h.hexdigest()
