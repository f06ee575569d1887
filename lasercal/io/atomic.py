"""Atomic file output: write beside the target, then rename, so no reader sees half a file.

Use it for single files (a rig file); a folder of outputs that must change as one unit goes
through :mod:`lasercal.io.outdir`.
"""

from __future__ import annotations

import contextlib
import os
import uuid
from collections.abc import Iterator
from pathlib import Path

__all__ = ["atomic_path", "atomic_write_bytes", "atomic_write_text"]


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` if the block succeeds.

    The temporary file keeps ``path``'s suffix, so writers that choose the format from the file
    name (OpenCV, open3d, matplotlib) work. On an exception the temporary file is removed and
    ``path`` is left as it was.

    Parameters
    ----------
    path : path-like
        Final location; its folder must exist.

    Yields
    ------
    Path
        Where to write.
    """
    path = Path(path)
    # Not tempfile.mkstemp: its files are mode 0600, and the renamed output should get the
    # permissions the user's umask gives any new file. Exclusive creation keeps names unique.
    tmp_path = path.with_name(f".{path.stem}.{uuid.uuid4().hex[:12]}.tmp{path.suffix}")
    tmp_path.open("xb").close()
    try:
        yield tmp_path
        os.replace(tmp_path, path)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` atomically.

    Parameters
    ----------
    path : path-like
    data : bytes
    """
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically.

    Parameters
    ----------
    path : path-like
    text : str
    """
    atomic_write_bytes(path, text.encode("utf-8"))
