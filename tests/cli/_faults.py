"""Fault injection for the commands that write a folder: stop a run at a chosen point.

:func:`kill_at` makes a run raise ``KeyboardInterrupt`` (what Ctrl-C raises) right after a
chosen writer returns, after the manifest, or between the two renames of
:func:`lasercal.io.outdir.output_folder`, and records the complete new folder as it stood
when its manifest was written. A test then checks that the output folder holds, file by file,
either the earlier run or that new run, never a mix (:func:`folder_files`).
"""

import functools
import importlib
import json
import os
from pathlib import Path

from lasercal.io import outdir
from lasercal.io.outdir import MANIFEST_NAME


def folder_files(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` by relative path: its bytes (the manifest without its time)."""
    files = {}
    for p in sorted(folder.rglob("*")):
        if p.is_file():
            data = p.read_bytes()
            if p.name == MANIFEST_NAME:
                manifest = json.loads(data)
                manifest.pop("created_utc")
                data = json.dumps(manifest, sort_keys=True).encode()
            files[p.relative_to(folder).as_posix()] = data
    return files


def siblings(target: Path) -> list[Path]:
    """The temporary and old folders of ``output_folder`` beside ``target``."""
    return sorted(p for p in target.parent.iterdir()
                  if p.name.startswith(f".{target.name}.lasercal-"))


class Kill:
    """Where a run was stopped and the new folder as it was complete (None: never complete)."""

    def __init__(self) -> None:
        self.new: dict[str, bytes] | None = None


def kill_at(monkeypatch, point: str, *, call: int = 1) -> Kill:
    """Raise KeyboardInterrupt in the next run at ``point``.

    Parameters
    ----------
    monkeypatch : pytest fixture
    point : str
        ``"module.function"`` or ``"module.Class.method"``: after its ``call``-th call returns;
        ``"manifest"``: after the manifest is written; ``"swap"``: between renaming the
        previous folder aside and the new one in; ``"cleanup"``: when the old folder is being
        deleted, after the new one is in place.
    call : int
        Which call of ``point`` to stop after.
    """
    kill = Kill()
    write_manifest = outdir._write_manifest

    def manifest_then_record(tmp, command):
        write_manifest(tmp, command)
        kill.new = folder_files(tmp)
        if point == "manifest":
            raise KeyboardInterrupt

    monkeypatch.setattr(outdir, "_write_manifest", manifest_then_record)
    if point == "swap":
        _stop_rename(monkeypatch, 2)
    elif point == "cleanup":
        rmtree = outdir.shutil.rmtree

        def stop_on_old(path, *args, **kwargs):
            if ".lasercal-old-" in str(path):
                raise KeyboardInterrupt
            rmtree(path, *args, **kwargs)

        monkeypatch.setattr(outdir.shutil, "rmtree", stop_on_old)
    elif point != "manifest":
        owner, name = _resolve(point)
        monkeypatch.setattr(owner, name, _after(getattr(owner, name), call))
    return kill


def _stop_rename(monkeypatch, n: int) -> None:
    calls, rename = [], os.rename

    def flaky(src, dst):
        calls.append(dst)
        if len(calls) == n:
            raise KeyboardInterrupt
        rename(src, dst)

    monkeypatch.setattr(os, "rename", flaky)


def _resolve(point: str):
    parts = point.split(".")
    for i in range(len(parts) - 1, 0, -1):
        try:
            owner = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for attr in parts[i:-1]:
            owner = getattr(owner, attr)
        return owner, parts[-1]
    raise ValueError(point)


def _after(fn, call: int):
    count = [0]

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        out = fn(*args, **kwargs)
        count[0] += 1
        if count[0] == call:
            raise KeyboardInterrupt
        return out

    return wrapper
