"""Writing results and state files: atomically, with the commit they came from.

Every result, table and checkpoint of the project is written through
:func:`atomic_write`: a temporary file in the same folder, fsync, then
``os.replace``, so a reader (or a crash) never sees half a file.

Pure Python.
"""

from __future__ import annotations

import hashlib
import io
import os
import pathlib
import subprocess
import tempfile


def _umask() -> int:
    mask = os.umask(0)  # the only way to read it is to set it
    os.umask(mask)
    return mask


def atomic_write(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically: temp file in the same folder + fsync + os.replace.

    An error names ``path`` (not the temporary file) and leaves no temporary file.
    """
    path = pathlib.Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as error:
        raise OSError(error.errno, error.strerror, str(path)) from None
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(temporary, 0o666 & ~_umask())  # mkstemp makes it private; results are not
        os.replace(temporary, path)
    except BaseException as error:
        try:
            os.unlink(temporary)
        except FileNotFoundError:
            pass
        if isinstance(error, OSError):
            raise OSError(error.errno, error.strerror, str(path)) from None
        raise
    try:  # make the rename itself durable
        dir_fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)
    except OSError:
        pass


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    atomic_write(path, text.encode("utf-8"))


def atomic_write_npz(path: str | os.PathLike, arrays: dict) -> None:
    """``arrays`` (name -> numpy array) as a compressed ``.npz``, written by :func:`atomic_write`."""
    import numpy as np  # only the writers of arrays need it

    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    atomic_write(path, buffer.getvalue())


def sha256_of(path: str | os.PathLike) -> str:
    """The SHA-256 of a file's bytes, in hex (what results record of the files they were made from)."""
    return hashlib.sha256(pathlib.Path(path).read_bytes()).hexdigest()


def git_commit(repo: str | os.PathLike | None = None) -> str:
    """The commit of the source tree (``+dirty`` if it has local changes), or ``"unknown"``."""
    where = pathlib.Path(repo) if repo is not None else pathlib.Path(__file__).resolve().parent
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=where, capture_output=True, text=True, timeout=10, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"], cwd=where, capture_output=True, text=True, timeout=10
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return commit + ("+dirty" if dirty else "")
