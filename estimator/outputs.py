"""Output files that are checked before the work and written whole or not at all.

- :func:`check_output_file` / :func:`check_output_dir` refuse, before any work starts, a destination that is
  a folder where a file is wanted (or the reverse), lies on a pseudo file system, or cannot be written.
- :class:`PendingOutputs` stages every file of a command beside its destination and moves them into place
  together at the end; if anything fails first, nothing is left behind. Each move keeps the mode of the file
  it replaces (a new file gets the mode the umask gives) and writes through a symbolic link to its target.
- :func:`check_distinct` refuses, before any work, an output that is one of the command's inputs or another of
  its outputs (compared after resolving symbolic links, and by inode for hard links).
- :func:`note_interrupt` / :func:`interrupted`: the command line records a Ctrl-C here, and
  :meth:`PendingOutputs.commit` refuses to move files into place after one.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from .core.errors import InputError

PSEUDO_FS = ("/proc", "/sys", "/dev")


def _existing_ancestor(p: Path) -> Path:
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _check_creatable(p: Path, real: Path, start: Path, flag: str) -> None:
    """Refuse a pseudo file system, or a path whose first existing ancestor (from ``start`` up) is a file or
    cannot be written."""
    if any(str(real) == fs or str(real).startswith(fs + "/") for fs in PSEUDO_FS):
        raise InputError(f"{flag}: {p} is on a pseudo file system ({real.parts[1]}); write to a real folder")
    anc = _existing_ancestor(start)
    if not anc.is_dir():
        raise InputError(f"{flag}: cannot create {p}: {anc} is a file, not a folder")
    if not os.access(anc, os.W_OK | os.X_OK):
        raise InputError(f"{flag}: cannot write {p}: {anc} is not writable")


def _check_named(path, flag: str, what: str) -> None:
    """An empty path names no output (``Path("")`` is the current folder): refused, not read as "here"."""
    if not str(path).strip():
        raise InputError(f"{flag}: the path is empty; give a {what} name")


def check_output_file(path, flag: str, suffixes=None) -> Path:
    """``path`` as it will be written (symbolic links followed); InputError naming ``flag`` when it can't.
    ``suffixes`` (lower case, with the dot), when given, are the file types the command can write."""
    _check_named(path, flag, "file")
    p = Path(path)
    real = Path(os.path.realpath(p))
    if real.is_dir():
        raise InputError(f"{flag}: {p} is a folder; give a file name")
    if suffixes is not None and p.suffix.lower() not in suffixes:
        what = f"cannot write a {p.suffix!r} file" if p.suffix else "the name has no extension to say the file type"
        raise InputError(f"{flag}: {p}: {what}; use {', '.join(sorted(suffixes))}")
    _check_creatable(p, real, real.parent, flag)
    if real.exists() and not os.access(real, os.W_OK):
        raise InputError(f"{flag}: cannot write {p}: the file is read-only")
    return real


def check_output_dir(path, flag: str) -> Path:
    """A folder that a command will create or fill; InputError naming ``flag`` if it cannot be."""
    _check_named(path, flag, "folder")
    p = Path(path)
    real = Path(os.path.realpath(p))
    if real.exists() and not real.is_dir():
        raise InputError(f"{flag}: {p} is a file, not a folder")
    _check_creatable(p, real, real, flag)
    return real


def _file_key(path) -> tuple:
    """What identifies a file: its path with every symbolic link resolved, and (st_dev, st_ino) when it exists,
    so two hard links to one file are one file."""
    real = os.path.realpath(path)
    try:
        st = os.stat(real)
        return real, (st.st_dev, st.st_ino)
    except OSError:
        return real, None


def check_distinct(outputs, inputs=()) -> None:
    """Refuse, before any work, an output that would land on an input or on another output of the command.

    ``outputs`` are ``(path, flag)`` pairs (a None path is skipped); ``inputs`` are ``(path, what)`` pairs, e.g.
    ``(frame, "PATH frame")``. Paths are compared after resolving symbolic links (and by inode, for hard links)."""
    def same(a, b):
        return a[0] == b[0] or (a[1] is not None and a[1] == b[1])

    seen: list[tuple[tuple, str, str]] = []
    for path, flag in outputs:
        if path is None:
            continue
        key = _file_key(path)
        for other_key, other_path, other_flag in seen:
            if same(key, other_key):
                raise InputError(f"{flag}: {path} is also the output of {other_flag} ({other_path}); give each "
                                 f"output its own file name")
        seen.append((key, str(path), flag))
    if not seen:
        return
    for path, what in inputs:
        if path is None:
            continue
        key = _file_key(path)
        for out_key, out_path, flag in seen:
            if same(key, out_key):
                raise InputError(f"{flag}: {out_path} is an input ({what} {path}); writing it would destroy that "
                                 f"input, so pick another file name")


# What exit 130 promises: the command was interrupted before its outputs landed, and every destination is as
# it was. Once a command's outputs have landed (PendingOutputs.commit), a Ctrl-C can no longer undo them, so the
# command line lets it finish (its last "wrote ..." lines) and end as it would have, with 0.
_INTERRUPT = {"seen": False, "landed": False}


def note_interrupt() -> None:
    """Record a Ctrl-C (the command line's SIGINT handler calls this)."""
    _INTERRUPT["seen"] = True


def interrupted() -> bool:
    return _INTERRUPT["seen"]


def outputs_landed() -> bool:
    """Whether a :class:`PendingOutputs` of this command has moved its files into place."""
    return _INTERRUPT["landed"]


def clear_interrupt() -> None:
    _INTERRUPT["seen"] = False
    _INTERRUPT["landed"] = False


def _umask_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def final_mode(dest) -> int:
    """The mode a file moved onto ``dest`` should get: the mode of the file it replaces, else the one the umask
    gives a new file (a temporary file from :func:`tempfile.mkstemp` is 0600 whatever the umask)."""
    try:
        return os.stat(dest).st_mode & 0o7777
    except OSError:
        return _umask_mode()


class PendingOutputs:
    """Stage files, then :meth:`commit` them all; use as a context manager so a failure removes the staged
    files and leaves every destination as it was."""

    def __init__(self):
        self._staged: list[tuple[Path, Path]] = []  # (temporary file, real destination)

    def stage(self, path, flag: str) -> Path:
        """A temporary path to write ``path``'s content to (in the destination's folder, which is created)."""
        real = check_output_file(path, flag)
        real.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{real.name}.", suffix=real.suffix or ".tmp", dir=real.parent)
        os.close(fd)
        self._staged.append((Path(tmp), real))
        return Path(tmp)

    def in_folder(self, folder, flag: str = "--out"):
        """``name -> stage(folder / name, flag)``: the files of a report folder, staged to land together."""
        return lambda name: self.stage(Path(folder) / name, flag)

    def commit(self) -> None:
        """Move every staged file into place, all or none: a Ctrl-C before the commit (one some library
        swallowed included) leaves every destination as it was; from the moment the files start to move, a Ctrl-C
        is too late to undo them (:func:`outputs_landed`), and the command line lets them all land.
        (Python runs its signal handlers in the main thread between bytecodes, so the flag set first is seen by
        any Ctrl-C that comes after it.) Commit once, at the command's end: after it, the command line lets the
        command finish its last words rather than stop."""
        if not self._staged:
            return
        for tmp, real in self._staged:  # every mode first: a failure here leaves every destination as it was
            os.chmod(tmp, final_mode(real))
        _INTERRUPT["landed"] = True  # then: from here the command line's SIGINT handler lets the files land
        if interrupted():  # a Ctrl-C that some library swallowed: leave every destination as it was
            _INTERRUPT["landed"] = False
            raise KeyboardInterrupt
        for tmp, real in self._staged:
            os.replace(tmp, real)
        self._staged = []

    def discard(self) -> None:
        for tmp, _ in self._staged:
            try:
                tmp.unlink()
            except FileNotFoundError:
                pass
        self._staged = []

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        self.discard()  # after commit() there is nothing left to discard
        return False
