"""The output folder as one unit: all or nothing, debris of killed runs, foreign folders."""

import json
import os
import subprocess
import sys
import textwrap

import pytest

from lasercal import __version__
from lasercal.errors import LasercalError
from lasercal.io import outdir
from lasercal.io.outdir import MANIFEST_NAME, output_folder, recover_output_folder
from tests.cli._faults import folder_files, siblings


def _run(target, files, **kw):
    with output_folder(target, command="test", **kw) as tmp:
        for name, text in files.items():
            (tmp / name).parent.mkdir(parents=True, exist_ok=True)
            (tmp / name).write_text(text)


def _dead_pid():
    p = subprocess.Popen([sys.executable, "-c", ""])
    p.wait()
    return p.pid


def test_success_moves_the_files_in_with_a_manifest_written_last(tmp_path):
    target = tmp_path / "out"
    _run(target, {"a.txt": "a", "sub/b.txt": "b"})
    assert folder_files(target) == {"a.txt": b"a", "sub/b.txt": b"b",
                                    MANIFEST_NAME: folder_files(target)[MANIFEST_NAME]}
    manifest = json.loads((target / MANIFEST_NAME).read_text())
    assert manifest["command"] == "test" and manifest["lasercal_version"] == __version__
    assert manifest["files"] == ["a.txt", "sub/b.txt"]          # the manifest itself excluded
    assert manifest["created_utc"].endswith("+00:00")
    assert siblings(target) == []


def test_a_rerun_replaces_the_folder_and_its_stale_files(tmp_path):
    target = tmp_path / "out"
    _run(target, {"a.txt": "a", "laser.png": "old plot"})
    _run(target, {"a.txt": "A"})
    assert set(folder_files(target)) == {"a.txt", MANIFEST_NAME}
    assert (target / "a.txt").read_text() == "A"


@pytest.mark.parametrize("exc", [RuntimeError, KeyboardInterrupt])
def test_an_error_or_ctrl_c_in_the_block_leaves_the_previous_folder(tmp_path, exc):
    target = tmp_path / "out"
    _run(target, {"a.txt": "a"})
    before = folder_files(target)
    with pytest.raises(exc), output_folder(target, command="test") as tmp:
        (tmp / "a.txt").write_text("new")
        raise exc
    assert folder_files(target) == before and siblings(target) == []


def test_ctrl_c_between_the_two_renames_puts_the_old_folder_back(tmp_path, monkeypatch):
    target = tmp_path / "out"
    _run(target, {"a.txt": "a"})
    before = folder_files(target)
    calls, rename = [], os.rename

    def flaky(src, dst):
        calls.append(dst)
        if len(calls) == 2:             # old moved aside; the new one not yet in
            raise KeyboardInterrupt
        rename(src, dst)

    monkeypatch.setattr(os, "rename", flaky)
    with pytest.raises(KeyboardInterrupt):
        _run(target, {"a.txt": "new"})
    assert folder_files(target) == before and siblings(target) == []


def test_a_hard_kill_between_the_renames_is_repaired_by_the_next_run(tmp_path):
    target = tmp_path / "out"
    _run(target, {"a.txt": "a"})
    before = folder_files(target)
    script = textwrap.dedent(f"""
        import os, signal
        from lasercal.io.outdir import output_folder
        rename, calls = os.rename, []
        def kill_on_second(src, dst):
            calls.append(dst)
            if len(calls) == 2:
                os.kill(os.getpid(), signal.SIGKILL)
            rename(src, dst)
        os.rename = kill_on_second
        with output_folder({str(target)!r}, command="test") as tmp:
            (tmp / "a.txt").write_text("new")
    """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True)
    assert done.returncode == -9, done.stderr
    # killed between the renames: no target; the old folder aside and the complete new one
    assert not target.exists()
    assert sorted(p.name.split("-")[1] for p in siblings(target)) == ["old", "tmp"]
    recover_output_folder(target)
    assert folder_files(target) == before and siblings(target) == []


def test_debris_of_dead_runs_is_cleaned_and_other_files_are_not(tmp_path):
    target = tmp_path / "out"
    _run(target, {"a.txt": "a"})
    dead = _dead_pid()
    for name in (f".out.lasercal-tmp-{dead}-0123abcd", f".out.lasercal-old-{dead}-4567ef01"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "x.png").write_text("half")
    live = tmp_path / f".out.lasercal-tmp-{os.getppid()}-89abcdef"   # a running process's
    live.mkdir()
    (tmp_path / ".out.mine").mkdir()                                 # not our pattern
    (tmp_path / ".other.lasercal-tmp-1-00000000").mkdir()            # another folder's
    _run(target, {"a.txt": "b"})
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        ["out", live.name, ".out.mine", ".other.lasercal-tmp-1-00000000"])


def test_a_foreign_non_empty_folder_is_refused_unless_forced(tmp_path):
    target = tmp_path / "photos"
    target.mkdir()
    (target / "holiday.jpg").write_bytes(b"jpeg")
    with pytest.raises(LasercalError, match=r"photos: the folder is not empty and lasercal did "
                       r"not write it .*--force"):
        _run(target, {"a.txt": "a"})
    assert folder_files(target) == {"holiday.jpg": b"jpeg"}
    _run(target, {"a.txt": "a"}, force=True)
    assert set(folder_files(target)) == {"a.txt", MANIFEST_NAME}


def test_an_empty_folder_is_used_and_a_file_is_refused(tmp_path):
    (tmp_path / "empty").mkdir()
    _run(tmp_path / "empty", {"a.txt": "a"})
    assert (tmp_path / "empty" / "a.txt").is_file()
    (tmp_path / "file").write_text("x")
    with pytest.raises(LasercalError, match="file: exists and is not a folder"):
        _run(tmp_path / "file", {}, force=True)


def test_an_unwritable_parent_fails_before_the_block_runs(tmp_path):
    parent = tmp_path / "ro"
    parent.mkdir()
    parent.chmod(0o500)
    try:
        if os.access(parent, os.W_OK):
            pytest.skip("running as root: chmod does not stop writes")
        ran = []
        with pytest.raises(LasercalError, match="ro/out: cannot create the output folder"):
            with output_folder(parent / "out", command="test"):
                ran.append(True)
        assert ran == []
    finally:
        parent.chmod(0o700)


def test_kept_files_are_carried_into_the_new_folder(tmp_path):
    target = tmp_path / "out"
    _run(target, {"cache/c.npz": "cached", "a.txt": "a"})
    with output_folder(target, command="test", keep=["cache/c.npz", "missing.npz"]) as tmp:
        assert (tmp / "cache/c.npz").read_text() == "cached"
        assert not (tmp / "a.txt").exists()
    assert set(folder_files(target)) == {"cache/c.npz", MANIFEST_NAME}


def test_missing_parents_are_created(tmp_path):
    _run(tmp_path / "a" / "b" / "out", {"x.txt": "x"})
    assert (tmp_path / "a" / "b" / "out" / "x.txt").is_file()
    assert outdir.MANIFEST_NAME in folder_files(tmp_path / "a" / "b" / "out")
