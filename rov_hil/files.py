"""Writing outputs so that nothing is lost: a file appears whole or not at all, and only a
regular file is ever replaced.

Every writer of the project that makes a file a user asked for goes through here:

    write_atomic(path, data)           bytes or text, whole
    with StagedFile(path) as tmp:      a writer that wants a path (pyarrow, matplotlib, Rerun)
        write_to(tmp)                  ... renamed onto path when the block succeeds
    with staged_folder(out) as tmp:    a folder of files (a diagnosis report), moved into
        ...                            out when the block succeeds

The temporary file is made in the destination's own folder (a rename never crosses file
systems), named `.NAME.XXXX.partial.EXT` (hidden, and with the real suffix for writers that
read it), and removed when the block fails: a failed write leaves nothing, and a file being
replaced is untouched until the new one is complete. A destination that exists and is not a
regular file (a device, a FIFO, a socket, a folder) is refused, never replaced; a symbolic
link is followed, so the file it points at is the one replaced and the link stays.

A replaced file keeps its permission bits; a new one gets the usual 0666 less the umask
(mode= overrides both: a key file is 0600).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import stat
import tempfile
from pathlib import Path

from rov_hil.errors import UserError

_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISFIFO, "a FIFO"), (stat.S_ISSOCK, "a socket"))


def what_is(path: str | os.PathLike) -> str | None:
    """What stands at path when it is not a regular file ('a FIFO', 'a dangling symbolic
    link', ...), following symbolic links; None for a regular file or nothing at all."""
    p = Path(path)
    try:
        mode = p.stat().st_mode
    except FileNotFoundError:
        return "a dangling symbolic link" if p.is_symlink() else None
    if stat.S_ISREG(mode):
        return None
    return next((words for test, words in _KINDS if test(mode)), "not a regular file")


def refuse_unless_regular(path: str | os.PathLike, label: str | None = None) -> None:
    """One-line UserError when path exists and is anything but a regular file."""
    kind = what_is(path)
    if kind is not None:
        raise UserError(f"{label or path}: is {kind}, not a regular file; an output only ever replaces a regular file")


def destination(path: str | os.PathLike) -> Path:
    """Where a write to path lands: the file a symbolic link points at, else path itself."""
    p = Path(path)
    return Path(os.path.realpath(p)) if p.is_symlink() else p


def _umask() -> int:
    umask = os.umask(0)
    os.umask(umask)
    return umask


def new_file_mode() -> int:
    """0666 less the umask: the permissions a new file gets from open()."""
    return 0o666 & ~_umask()


class StagedFile:
    """A file written under a temporary name beside its destination and renamed onto it by
    commit(); discard() removes it. As a context manager: the temporary Path, committed when
    the block ends normally and discarded when it raises."""

    def __init__(self, path: str | os.PathLike, *, mode: int | None = None) -> None:
        self.path = destination(path)
        refuse_unless_regular(self.path)
        self.mode = mode
        name = self.path.name
        fd, tmp = tempfile.mkstemp(dir=self.path.parent, prefix=f".{Path(name).stem}.",
                                   suffix=f".partial{self.path.suffix}")
        os.close(fd)
        self.tmp = Path(tmp)

    def commit(self) -> Path:
        """The temporary file, made durable, in place of the destination; returns it."""
        refuse_unless_regular(self.path)  # nothing else may have appeared there meanwhile
        fd = os.open(self.tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        if self.mode is not None:
            mode = self.mode
        elif self.path.exists():
            mode = self.path.stat().st_mode & 0o7777
        else:
            mode = new_file_mode()
        os.chmod(self.tmp, mode)
        os.replace(self.tmp, self.path)
        return self.path

    def discard(self) -> None:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.tmp)

    def __enter__(self) -> Path:
        return self.tmp

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            try:
                self.commit()
            except BaseException:
                self.discard()
                raise
        else:
            self.discard()


def write_atomic(path: str | os.PathLike, data: bytes | str, *, mode: int | None = None) -> Path:
    """Write data (text as UTF-8) to path whole, or leave path as it was."""
    raw = data.encode("utf-8") if isinstance(data, str) else data
    with StagedFile(path, mode=mode) as tmp:
        tmp.write_bytes(raw)
    return destination(path)


@contextlib.contextmanager
def staged_folder(path: str | os.PathLike):
    """A folder of outputs built under a temporary name beside `path` (yielded), moved into
    place when the block succeeds: a new folder by one rename, an existing one file by file
    (its other files are kept). When the block raises, the temporary folder is removed and
    `path` is as it was."""
    out = Path(path)
    tmp = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.partial-"))
    try:
        yield tmp
        _move_into(tmp, out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _move_into(src: Path, out: Path) -> None:
    if not (out.exists() or out.is_symlink()):
        os.chmod(src, 0o777 & ~_umask())  # mkdtemp makes it 0700; a new folder gets the usual mode
        os.rename(src, out)
        return
    if not out.is_dir():
        raise UserError(f"{out}: is {what_is(out) or 'a file'}, not a folder")
    for entry in sorted(src.iterdir()):
        target = out / entry.name
        if entry.is_dir():
            if target.exists() and not target.is_dir():
                raise UserError(f"{target}: is {what_is(target) or 'a file'}, not a folder")
            target.mkdir(exist_ok=True)
            _move_into(entry, target)
        else:
            refuse_unless_regular(target)
            os.replace(entry, destination(target))


__all__ = ["StagedFile", "destination", "new_file_mode", "refuse_unless_regular", "staged_folder", "what_is",
           "write_atomic"]
