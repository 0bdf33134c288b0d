"""Output files that are checked before the work and written whole or not at all.

- :func:`check_output_file` / :func:`check_output_dir` refuse, before any work starts, a destination that is
  a folder where a file is wanted (or the reverse), lies on a pseudo file system, or cannot be written.
- :class:`PendingOutputs` stages every file of a command beside its destination and moves them into place
  together at the end; if anything fails first, nothing is left behind. Each move keeps the mode of the file
  it replaces (a new file gets the mode the umask gives) and writes through a symbolic link to its target.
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


def check_output_file(path, flag: str) -> Path:
    """``path`` as it will be written (symbolic links followed); InputError naming ``flag`` when it can't."""
    p = Path(path)
    real = Path(os.path.realpath(p))
    if real.is_dir():
        raise InputError(f"{flag}: {p} is a folder; give a file name")
    _check_creatable(p, real, real.parent, flag)
    if real.exists() and not os.access(real, os.W_OK):
        raise InputError(f"{flag}: cannot write {p}: the file is read-only")
    return real


def check_output_dir(path, flag: str) -> Path:
    """A folder that a command will create or fill; InputError naming ``flag`` if it cannot be."""
    p = Path(path)
    real = Path(os.path.realpath(p))
    if real.exists() and not real.is_dir():
        raise InputError(f"{flag}: {p} is a file, not a folder")
    _check_creatable(p, real, real, flag)
    return real


def _umask_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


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

    def commit(self) -> None:
        for tmp, real in self._staged:
            mode = (real.stat().st_mode & 0o7777) if real.exists() else _umask_mode()
            os.chmod(tmp, mode)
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
