"""Atomic file output: a reader (or a later run) sees the whole file or none, never a part.

Every writer goes to a temporary sibling in the target's folder (same file system, so the final
:func:`os.replace` is atomic), flushes and fsyncs it, then renames it over the target. If anything
fails or the process is interrupted before the rename, the temporary file is removed and the old
target (if any) is left untouched; a process killed outright (SIGKILL) leaves at most a hidden
``.NAME.*.tmp`` sibling, never a partial ``NAME``.

This module is the only place in the package that opens output files for writing.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any

# mkstemp creates files 0600; outputs are ordinary files, readable as the umask allows
_MODE = 0o666


def _umask_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return _MODE & ~mask


def _fsync_dir(folder: Path) -> None:
    """Make the rename itself durable (best effort: not every platform opens folders)."""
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


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """A temporary path next to ``path``, renamed over it when the block exits without error.

    For libraries that write by file name (Open3D, ``savefig`` by name, ``imageio``): the
    temporary name keeps ``path``'s suffix, so format detection by extension still works.

    Parameters
    ----------
    path : path-like
        The final file; its folder is created if missing.

    Yields
    ------
    Path
        Where the block must write. It exists (empty) on entry; on error it is removed.
    """
    target = Path(path)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(
            prefix=f".{target.stem}.", suffix=f".tmp{target.suffix}", dir=target.parent
        )
    except OSError as e:
        # name the file the caller asked for, not the folder or the temporary name
        err = (
            "parent is not a folder"
            if target.parent.exists() and not target.parent.is_dir()
            else e.strerror
        )
        raise type(e)(e.errno, err, str(target)) from e
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        if not tmp.is_file():
            raise OSError(f"{target}: the writer left no file behind")
        # a library that wrote by name may have closed without syncing
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.chmod(tmp, _umask_mode())
        os.replace(tmp, target)
        _fsync_dir(target.parent)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


@contextlib.contextmanager
def atomic_open(
    path: str | os.PathLike, mode: str = "w", newline: str | None = None, encoding: str = "utf-8"
) -> Iterator[IO[Any]]:
    """An open file object whose content replaces ``path`` atomically when the block exits.

    Parameters
    ----------
    path : path-like
        The final file.
    mode : {"w", "wb"}
        Text or binary.
    newline : str, optional
        As for :func:`open` (text mode only); ``""`` for CSV writers.
    encoding : str
        Text encoding (text mode only).
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_open: mode must be 'w' or 'wb', got {mode!r}")
    with atomic_path(path) as tmp:
        if mode == "wb":
            f = open(tmp, "wb")  # noqa: SIM115 - closed below, before the rename
        else:
            f = open(tmp, "w", newline=newline, encoding=encoding)  # noqa: SIM115
        with f:
            yield f
            f.flush()
            os.fsync(f.fileno())


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; returns the final path."""
    with atomic_open(path, "wb") as f:
        f.write(data)
    return Path(path)


def atomic_write_text(path: str | os.PathLike, text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically (newlines as given); returns the final path."""
    with atomic_open(path, "w", newline="", encoding=encoding) as f:
        f.write(text)
    return Path(path)


def atomic_write(
    path: str | os.PathLike, write: Callable[[IO[Any]], None], binary: bool = False
) -> Path:
    """Write through ``write(fileobj)`` (text with ``newline=""``, or binary) atomically."""
    with atomic_open(path, "wb" if binary else "w", newline=None if binary else "") as f:
        write(f)
    return Path(path)


def atomic_savefig(fig, path: str | os.PathLike, **kwargs) -> Path:
    """``fig.savefig`` into ``path`` atomically (the format follows the suffix unless given)."""
    p = Path(path)
    kwargs.setdefault("format", p.suffix.lstrip(".").lower() or "png")
    with atomic_open(p, "wb") as f:
        fig.savefig(f, **kwargs)
    return p
