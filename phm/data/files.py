"""Output files: check a target before anything is computed, then write it atomically.

``check_output_file`` / ``check_output_dir`` refuse a target that cannot be written (a
directory where a file is needed or the reverse, a folder that is not writable) with a
:class:`phm.errors.ParameterError` naming the parameter, the path and the rule; whether an
existing output may be replaced is the caller's policy (``phm`` commands: ``--overwrite``).
``atomic_write(path, write)`` lets ``write`` fill ``<path>.tmp`` in the same folder, then
renames it over ``path``: a reader sees the old file or the new one, never a partial one, and
the temporary is removed on any failure (a full disk, an interrupt).
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
from typing import Callable

from phm.errors import fail

__all__ = ["atomic_write", "atomic_write_bytes", "check_output_file", "check_output_dir"]


def atomic_write(path, write: Callable[[Path], object]) -> Path:
    """``write(tmp)`` fills ``<path>.tmp``; it is synced to disk and renamed over ``path``. On
    any failure the temporary is removed and the error raised (an OSError naming ``path``);
    ``path`` is left as it was."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    try:
        write(tmp)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):  # the cleanup never hides the cause
            tmp.unlink()
        if isinstance(exc, OSError) and exc.errno is not None and exc.filename in (None, str(tmp)):
            raise OSError(exc.errno, exc.strerror, str(path)) from exc  # the file the caller asked for
        raise
    return path


def atomic_write_bytes(path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (:func:`atomic_write`)."""
    atomic_write(path, lambda tmp: tmp.write_bytes(data))


def _writable_folder(where: str, path: Path) -> None:
    """The nearest existing folder of ``path`` is a directory this process may write in."""
    folder = path.parent
    while not folder.exists():
        folder = folder.parent
    if not folder.is_dir():
        fail(where, str(path), f"cannot be created: {folder} is a file, not a folder")
    if not os.access(folder, os.W_OK):
        fail(where, str(path), f"cannot be written: the folder {folder} is read-only or not writable")


def check_output_file(path, where: str = "output") -> Path:
    """The target of a file output, before anything is computed: not a directory, in a folder
    this process may write in (created when the file is written)."""
    path = Path(path)
    if path.is_dir():
        fail(where, str(path), "is a directory; a file name is needed")
    _writable_folder(where, path)
    return path


def check_output_dir(path, where: str = "output") -> Path:
    """The target of a folder output, before anything is computed: not a file, and a folder
    this process may write in (or one it may create)."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        fail(where, str(path), "is a file; a folder is needed")
    if path.is_dir() and not os.access(path, os.W_OK):
        fail(where, str(path), "cannot be written: the folder is read-only or not writable")
    if not path.exists():
        _writable_folder(where, path)
    return path
