"""A run's output folder as one unit: written aside, then moved into place, or not at all.

:func:`output_folder` gives a command a fresh temporary folder beside its target,
``.NAME.lasercal-tmp-<pid>-<hex>``, created before any work starts (an unwritable location
fails at once). When the block finishes without error it writes the manifest
(:data:`MANIFEST_NAME`: command, lasercal version, UTC time, the files) last, renames the
previous folder aside (``.NAME.lasercal-old-<pid>-<hex>``), renames the new one in and deletes
the old one. On any exception, Ctrl-C included, the temporary folder is removed and the previous
folder is left as it was. Readers therefore see either the whole earlier run or the whole new
one, never a mix, and no file of an earlier, different run survives a rerun.

A run killed outright (SIGKILL, power loss) leaves debris; the next run into the same folder
removes it, and if the kill fell between the two renames (target missing, an ``-old-`` sibling
present) it first puts the old folder back. Only siblings with this module's own name patterns
are touched, and none whose process (the ``<pid>`` in the name) is still running, so two
processes writing different runs into one folder do not delete each other's work (the later
rename wins).

A folder that exists, is not empty and has no manifest was not written by lasercal: it is
refused unless ``force=True``, so a typo in ``-o`` cannot delete someone's data.

Single files (``calibrate -o rig.yaml``) use :mod:`lasercal.io.atomic` instead.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import uuid
from collections.abc import Iterable, Iterator
from datetime import UTC, datetime
from pathlib import Path

from lasercal.errors import LasercalError

__all__ = ["MANIFEST_NAME", "output_folder", "recover_output_folder"]

#: The manifest inside every folder :func:`output_folder` writes.
MANIFEST_NAME = ".lasercal-run.json"
_TMP, _OLD = "lasercal-tmp", "lasercal-old"


@contextlib.contextmanager
def output_folder(path: str | os.PathLike[str], *, command: str, force: bool = False,
                  keep: Iterable[str] = ()) -> Iterator[Path]:
    """Write a run into a temporary folder; move it onto ``path`` only if the block succeeds.

    Parameters
    ----------
    path : path-like
        The output folder. Missing parent folders are created.
    command : str
        What wrote it (recorded in the manifest), e.g. ``"reconstruct"``.
    force : bool
        Replace an existing non-empty folder that has no manifest (one lasercal did not write).
        A folder that holds nothing but ``keep`` files is not refused.
    keep : iterable of str
        Files (relative paths) to copy from the previous folder into the new one before the
        block runs, where present: a cache the run reads and updates, the spec a data set is
        rendered from.

    Yields
    ------
    Path
        The empty temporary folder to write into.

    Raises
    ------
    LasercalError
        If ``path`` is a file, is a foreign non-empty folder (without ``force``), or its parent
        cannot be written.

    Examples
    --------
    >>> import tempfile
    >>> root = Path(tempfile.mkdtemp())
    >>> with output_folder(root / "out", command="doctest") as tmp:
    ...     _ = (tmp / "a.txt").write_text("a")
    >>> sorted(p.name for p in (root / "out").iterdir())
    ['.lasercal-run.json', 'a.txt']
    """
    target = Path(path)
    recover_output_folder(target)
    keep = tuple(keep)
    _refuse_foreign(target, force=force, keep=keep)
    tmp = _sibling(target, _TMP)
    try:
        tmp.parent.mkdir(parents=True, exist_ok=True)
        tmp.mkdir()
    except FileExistsError as err:  # a parent is a file (mkdir's own words say "File exists")
        raise LasercalError(f"{target}: cannot create the output folder ({err.filename} is "
                            "not a folder)") from None
    except OSError as err:
        raise LasercalError(f"{target}: cannot create the output folder "
                            f"({err.strerror or err})") from None
    try:
        _copy_kept(target, tmp, keep)
        yield tmp
        _write_manifest(tmp, command)
        _swap_in(tmp, target)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)  # gone already when the swap succeeded


def recover_output_folder(path: str | os.PathLike[str]) -> None:
    """Undo what a killed :func:`output_folder` run left beside ``path``.

    Removes the temporary and old siblings of runs no longer running; if ``path`` is missing
    and an old sibling exists (a kill between the two renames), renames the newest back first.

    Parameters
    ----------
    path : path-like
        The output folder.
    """
    target = Path(path)
    if not target.parent.is_dir():
        return
    stem = f".{target.name}."
    debris = [p for p in target.parent.iterdir()
              if p.name.startswith(stem) and _is_debris(p.name[len(stem):])]
    old = sorted((p for p in debris if _OLD in p.name), key=lambda p: p.stat().st_mtime)
    if old and not os.path.lexists(target):
        os.rename(old.pop(), target)
    for p in debris:
        if p.exists():
            shutil.rmtree(p, ignore_errors=True)


def _is_debris(tail: str) -> bool:
    """True for ``lasercal-tmp-<pid>-<hex>`` or ``lasercal-old-<pid>-<hex>`` of a dead process."""
    parts = tail.split("-")
    if len(parts) != 4 or "-".join(parts[:2]) not in (_TMP, _OLD) or not parts[2].isdigit():
        return False
    return not _alive(int(parts[2]))


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        # a run of this process that was interrupted (a notebook's Ctrl-C); runs of one
        # process into one folder do not overlap
        return False
    try:
        os.kill(pid, 0)
    except (ProcessLookupError, OverflowError):
        return False
    except PermissionError:
        return True  # another user's process
    return True


def _sibling(target: Path, kind: str) -> Path:
    return target.with_name(f".{target.name}.{kind}-{os.getpid()}-{uuid.uuid4().hex[:8]}")


def _refuse_foreign(target: Path, *, force: bool, keep: Iterable[str]) -> None:
    if not os.path.lexists(target):
        return
    if not target.is_dir():
        raise LasercalError(f"{target}: exists and is not a folder; choose another output "
                            "folder")
    kept = set(keep)
    if force or (target / MANIFEST_NAME).is_file() or all(
            p.name in kept and p.is_file() for p in target.iterdir()):
        return
    raise LasercalError(f"{target}: the folder is not empty and lasercal did not write it (no "
                        f"{MANIFEST_NAME}); choose another output folder, or use --force to "
                        "replace it")


def _copy_kept(target: Path, tmp: Path, keep: Iterable[str]) -> None:
    for name in keep:
        src = target / name
        if src.is_file():
            (tmp / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, tmp / name)


def _write_manifest(tmp: Path, command: str) -> None:
    from lasercal import __version__

    files = sorted(p.relative_to(tmp).as_posix() for p in tmp.rglob("*") if p.is_file())
    manifest = {"format_version": 1, "command": command, "lasercal_version": __version__,
                "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
                "files": files}
    (tmp / MANIFEST_NAME).write_text(json.dumps(manifest, indent=1) + "\n", encoding="utf-8")


def _swap_in(tmp: Path, target: Path) -> None:
    """Rename the previous folder aside, the new one in, and delete the old one."""
    if not os.path.lexists(target):
        os.rename(tmp, target)
        return
    old = _sibling(target, _OLD)
    os.rename(target, old)
    try:
        os.rename(tmp, target)
    except BaseException:
        os.rename(old, target)
        raise
    shutil.rmtree(old, ignore_errors=True)
