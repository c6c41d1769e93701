"""Writing a file whole: the one writer behind every file udviz writes.

:func:`write_text` writes what is at a path the way a careful ``>`` redirection would:

* a new or existing regular file is written to a unique temporary file beside it and
  renamed into place, so a failure leaves the old file (or nothing) and never half a
  file; a new file gets the mode any new file gets (``0o666`` less the umask), an existing
  one keeps its mode (and, where allowed, its owner and group);
* a symbolic link stays a link: its target is written that way (the temporary file lies
  beside the target);
* a device or a FIFO is written to directly (opened and written, never replaced); a FIFO
  that no process is reading is refused (``is a FIFO with no reader``) rather than
  waited on forever;
* an existing file, or the folder a regular file is written in, with no write permission
  bit at all (``mode & 0o222 == 0``) is refused, whoever runs udviz, root included: root
  may write anything, but a read-only report or folder is read-only on purpose;
* an empty path, a path holding a NUL byte, a folder, a socket, a missing or unwritable
  folder and a symlink loop are refused.

The rename replaces the directory entry: an existing regular file with other hard links
is not written through them; the other names keep the old content (a symbolic link, by
contrast, is followed).

:func:`check_writable` makes the same checks without writing, for a caller (the command
line) that wants to refuse a bad path before a long computation.
"""

from __future__ import annotations

import contextlib
import errno
import os
import stat
import tempfile
from pathlib import Path

__all__ = ["check_writable", "write_text"]


def check_writable(path: str | os.PathLike, *, what: str = "file") -> Path:
    """Check that :func:`write_text` could write ``path``, without writing anything.

    Parameters
    ----------
    path : str or os.PathLike
        The file to write.
    what : str
        What the file is (``"report"``, ``"--csv"``, ...): the messages start with it.

    Returns
    -------
    pathlib.Path
        ``path``, as a Path.

    Raises
    ------
    ValueError
        If ``path`` is empty, holds a NUL byte, ends with a separator, is a folder, a
        socket, a symlink loop or an existing file without any write permission (or one
        the caller may not write), or if its folder is missing, has no write permission
        bit (``is read-only``, root included) or is not writable by the caller.
    """
    raw, _, _ = _resolve(path, what)
    return Path(raw)


def write_text(path: str | os.PathLike, text: str, *, what: str = "file",
               encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` whole, or leave it as it was.

    See the module's description for what happens to links, devices, FIFOs and existing
    files; the checks are :func:`check_writable`'s. A regular file is replaced by renaming
    a temporary file over it, so a file with several hard links is detached: the path
    given gets the new text and the file's other hard links keep the old one.

    Parameters
    ----------
    path : str or os.PathLike
        The file to write.
    text : str
        Its new content, written as it is (no newline translation).
    what : str
        What the file is, for the messages.
    encoding : str
        The text's encoding.

    Returns
    -------
    pathlib.Path
        ``path``, as a Path (a link's own path, not its target's).

    Raises
    ------
    ValueError
        As for :func:`check_writable`, and for a FIFO that no process reads.
    OSError
        If the file could not be written after all (disk full, ...); a regular file is
        then as it was.
    """
    if not isinstance(text, str):
        raise ValueError(f"{what} text must be a str, got {type(text).__name__}")
    raw, target, st = _resolve(path, what)
    data = text.encode(encoding)  # an unencodable text fails before any file is touched
    if st is not None and not stat.S_ISREG(st.st_mode):  # a device or a FIFO
        with os.fdopen(_open_in_place(raw, target, st, what), "wb") as fh:
            fh.write(data)
        return Path(raw)
    folder, name = os.path.split(target)
    fd, tmp = tempfile.mkstemp(dir=folder or ".", prefix=f".{name[:120]}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
            if st is not None:
                if (st.st_uid, st.st_gid) != (os.geteuid(), os.getegid()):
                    with contextlib.suppress(OSError):  # kept where we are allowed to
                        os.fchown(fh.fileno(), st.st_uid, st.st_gid)
                os.fchmod(fh.fileno(), stat.S_IMODE(st.st_mode))
            else:
                os.fchmod(fh.fileno(), 0o666 & ~_umask())  # as a new file would be
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    return Path(raw)


def _open_in_place(raw: str, target: str, st: os.stat_result, what: str) -> int:
    """A write-only descriptor on a device or FIFO; a FIFO with no reader is refused.

    A FIFO is opened non-blocking first, so that one nobody reads fails at once (ENXIO)
    instead of blocking forever; the descriptor is then made blocking for the write.
    """
    if not stat.S_ISFIFO(st.st_mode):
        return os.open(target, os.O_WRONLY)
    try:
        fd = os.open(target, os.O_WRONLY | os.O_NONBLOCK)
    except OSError as exc:
        if exc.errno == errno.ENXIO:
            label = raw if target == raw else f"{raw} (a link to {target})"
            raise ValueError(f"{what} {label} is a FIFO with no reader; start a reader or "
                             "name a file") from None
        raise
    os.set_blocking(fd, True)
    return fd


def check_path(path: object, what: str) -> str:
    """``path`` as a str: a str or os.PathLike of str, not empty, without a NUL byte.

    The one owner of what a path argument is (the writer and :func:`read_report` call it).
    """
    try:
        raw = os.fspath(path)
    except TypeError:
        raise ValueError(f"{what} path must be a str or os.PathLike, got {path!r} "
                         f"({type(path).__name__})") from None
    if not isinstance(raw, str):
        raise ValueError(f"{what} path must be a str or os.PathLike of str, got {path!r} "
                         f"({type(path).__name__})")
    if raw == "":
        raise ValueError(f"{what} path is empty; name a file")
    if "\x00" in raw:
        raise ValueError(f"{what} path {raw!r} contains a NUL byte; name a file")
    return raw


def _resolve(path: str | os.PathLike, what: str) -> tuple[str, str, os.stat_result | None]:
    """The path as given, the file really written (a link's target) and its stat."""
    raw = check_path(path, what)
    if raw.endswith(os.sep) or (os.altsep and raw.endswith(os.altsep)):
        raise ValueError(f"{what} {raw} ends with {os.sep!r}: it names a folder; name a file")
    target = os.path.realpath(raw) if os.path.islink(raw) else raw
    label = raw if target == raw else f"{raw} (a link to {target})"
    try:
        st = os.stat(target)
    except FileNotFoundError:
        st = None
    except NotADirectoryError:
        st = None  # a folder on the way is a file: said below
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise ValueError(f"{what} {raw} is a symlink loop") from None
        raise ValueError(f"{what} {label} cannot be checked: {exc.strerror}") from None
    if os.path.islink(target):  # realpath stopped at a link: a loop
        raise ValueError(f"{what} {raw} is a symlink loop")
    if st is not None:
        mode = st.st_mode
        if stat.S_ISDIR(mode):
            raise ValueError(f"{what} {label} is a directory; name a file")
        if stat.S_ISSOCK(mode):
            raise ValueError(f"{what} {label} is a socket; name a file, a device or a FIFO")
        if mode & 0o222 == 0:  # refused for root too, who the OS would let write it
            raise ValueError(f"{what} {label} is read-only (mode {stat.S_IMODE(mode):04o}); "
                             "make it writable or choose another file")
        if not os.access(target, os.W_OK):
            raise ValueError(f"{what} {label} is not writable by this user (mode "
                             f"{stat.S_IMODE(mode):04o}, owner uid {st.st_uid}); choose "
                             "another file")
        if not stat.S_ISREG(mode):
            return raw, target, st  # a device or a FIFO: written in place
    folder = os.path.dirname(target) or "."
    if not os.path.isdir(folder):
        if os.path.exists(folder):
            raise ValueError(f"{what} {label}: {folder} is not a folder")
        raise ValueError(f"{what} {label}: folder {folder} does not exist")
    try:
        folder_mode = os.stat(folder).st_mode
    except OSError as exc:
        raise ValueError(f"{what} {label}: folder {folder} cannot be checked: "
                         f"{exc.strerror}") from None
    if folder_mode & 0o222 == 0:  # refused for root too, as a read-only file is
        raise ValueError(f"{what} {label}: folder {folder} is read-only (mode "
                         f"{stat.S_IMODE(folder_mode):04o}); make it writable or choose "
                         "another folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ValueError(f"{what} {label}: folder {folder} is not writable")
    return raw, target, st


def _umask() -> int:
    """The process's umask, read without changing it where the system allows."""
    with (contextlib.suppress(OSError, ValueError, IndexError),
          open("/proc/self/status", encoding="ascii") as fh):
        for line in fh:
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    mask = os.umask(0o077)  # elsewhere: set and restore (briefly process-wide)
    os.umask(mask)
    return mask
