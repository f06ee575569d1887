"""Hostile inputs: tiny or absurd files that must be refused quickly, or read in bounded time.

    python benchmarks/bench_hostile.py                   # every case, one table
    python benchmarks/bench_hostile.py --only alias --timeout 60

Each case is built on the fly in a temporary folder and run in its own process, either a
loader call (``python bench_hostile.py --child KIND FILE``) or a black-box ``lasercal`` command.
The table gives the outcome (rejected, with the first line of its message; finished; crashed,
with the exit code; timed out), the wall time of the process (interpreter start and imports
included; a baseline row shows that share), the loader call's own time where there is one, and
the process's peak resident memory (``os.wait4``'s rusage of that child alone). "Limit" is the
bound lasercal states for that input.
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

_BOX = "[\u2500-\u257f]"      # rich's box-drawing characters
_CYLINDER = "  - {{center: [{x:.2f}, 1.5], radius: 0.25, height: 0.6, albedo: 0.6}}\n"


@dataclass(frozen=True)
class Case:
    """One hostile input: ``build(folder)`` writes it and returns the command to run."""

    name: str
    limit: str
    build: Callable[[Path], list[str]]


@dataclass(frozen=True)
class Outcome:
    case: Case
    outcome: str
    message: str
    wall_s: float
    call_s: float | None
    peak_rss_mb: float


# ---------------------------------------------------------------------------------------------
# Building the inputs


def _child(kind: str, *args: str | Path) -> list[str]:
    return [sys.executable, str(Path(__file__).resolve()), "--child", kind, *map(str, args)]


def _cli(*args: str | Path) -> list[str]:
    return [sys.executable, "-m", "lasercal", *map(str, args)]


def _write(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return path


def _alias_bomb() -> str:
    """Nine levels of nine aliases each: 9**9 (387 million) leaves in about 300 bytes."""
    lines = ["a: &a [x, x, x, x, x, x, x, x, x]"]
    for i in range(1, 9):
        prev, name = chr(96 + i), chr(97 + i)
        lines.append(f"{name}: &{name} [{', '.join([f'*{prev}'] * 9)}]")
    return "\n".join(lines) + "\ncylinders: [*i]\n"


def _cylinders(n: int) -> str:
    return "cylinders:\n" + "".join(_CYLINDER.format(x=i * 0.01) for i in range(n))


def _rig(folder: Path, name: str = "rig.yaml", *, width: int = 640, height: int = 480,
         extra: str = "") -> Path:
    from lasercal.camera import Camera
    from lasercal.io.rigfile import dumps_rig
    from lasercal.laser_plane import LaserPlane
    from lasercal.rig import Rig

    f = 600.0 * width / 640
    cam = Camera.ideal(width, height, f, dist=[-0.2, 0.05, 0, 0, 0])
    rig = Rig(camera=cam, laser=LaserPlane.from_tilt_baseline(np.deg2rad(5.0), 0.06),
              camera_quality={"rms_px": 0.2, "per_view_rms_px": [0.1, 0.2]})
    return _write(folder, name, dumps_rig(rig) + extra)


def _png_bomb(folder: Path) -> Path:
    """A valid 8x8 PNG whose IHDR (CRC recomputed) claims 40000x40000 pixels."""
    ok, buf = cv2.imencode(".png", np.zeros((8, 8), np.uint8))
    data = bytearray(buf.tobytes())
    assert ok and data[12:16] == b"IHDR"
    data[16:24] = (40000).to_bytes(4, "big") * 2
    data[29:33] = zlib.crc32(bytes(data[12:29])).to_bytes(4, "big")
    (folder / "frames").mkdir()
    path = folder / "frames" / "bomb.png"
    path.write_bytes(bytes(data))
    return path


def _png_bilevel(folder: Path) -> Path:
    """A real 20000x20000 1-bit PNG (small on disk, 400 MB once decoded to 8 bits)."""
    (folder / "frames").mkdir()
    path = folder / "frames" / "big.png"
    cv2.imwrite(str(path), np.zeros((20000, 20000), np.uint8), [cv2.IMWRITE_PNG_BILEVEL, 1])
    return path


def _symlink_loop(folder: Path) -> str:
    run = folder / "run"
    run.mkdir()
    cv2.imwrite(str(run / "f0.png"), np.zeros((480, 640), np.uint8))
    os.symlink(run, run / "loop")            # run/loop -> run: every depth matches again
    return f"{run}/**/*.png"


def _poses(folder: Path, rows: str, *, bom: bool = False) -> Path:
    path = folder / "poses.csv"
    path.write_bytes((("\ufeff" if bom else "") + "frame,t,x,y,theta\n" + rows).encode())
    return path


def _cases() -> list[Case]:
    return [
        Case("baseline: interpreter + lasercal imports", "-",
             lambda d: _child("world", _write(d, "w.yaml", "cylinders: []\n"))),
        Case("world: alias bomb (9 levels x 9)", "no anchors/aliases",
             lambda d: _child("world", _write(d, "w.yaml", _alias_bomb()))),
        Case("world: recursive alias", "no anchors/aliases",
             lambda d: _child("world", _write(d, "w.yaml", "cylinders: &c [*c]\n"))),
        Case("world: 100000 nested '['", "depth 32",
             lambda d: _child("world", _write(d, "w.yaml", "cylinders: " + "[" * 100_000))),
        Case("world: 33 nested block mappings", "depth 32",
             lambda d: _child("world", _write(d, "w.yaml", "".join(
                 " " * i + f"k{i}:\n" for i in range(33)) + " " * 33 + "v\n"))),
        Case("world: 10 MB + 1 byte", "10 MB",
             lambda d: _child("world", _write(d, "w.yaml", "cylinders: []\n#" + "x" * (
                 10 * 2**20 - 14) + "\n"))),
        Case("world: 10,000 cylinders (0.7 MB)", "linear time",
             lambda d: _child("world", _write(d, "w.yaml", _cylinders(10_000)))),
        Case("world: 100,000 cylinders (6.7 MB)", "linear time",
             lambda d: _child("world", _write(d, "w.yaml", _cylinders(100_000)))),
        Case("rig: 200000x200000 px", "20000 px a side",
             lambda d: _child("rig", _big_rig(d, 200_000, 200_000))),
        Case("rig: 20000x20000 px", "50 Mpx",
             lambda d: _child("rig", _big_rig(d, 20_000, 20_000))),
        Case("rig: 10000x5000 px + Triangulator, plane_region", "4.2 Mpx, 2**20 rays",
             lambda d: _child("triangulator", _big_rig(d, 10_000, 5_000))),
        Case("rig: 2048x2048 px + Triangulator, plane_region", "4.2 Mpx, 2**20 rays",
             lambda d: _child("triangulator", _big_rig(d, 2048, 2048))),
        Case("rig: provenance: 5", "types checked",
             lambda d: _child("rig", _rig(d, extra="provenance: 5\n"))),
        Case("rig: camera_quality: [1, 2]", "types checked",
             lambda d: _child("rig", _typed_rig(d, "camera_quality", "[1, 2]"))),
        Case("calibrate --camera rig with aliases", "no anchors/aliases",
             lambda d: _cli("calibrate", "--camera", _alias_rig(d), "--stripes",
                            Path(__file__).resolve().parents[1] / "calib_data" / "stripes",
                            "-o", d / "out.yaml")),
        Case("poses: x = 1e8", "|x|, |y| <= 1e5 m",
             lambda d: _child("poses", _poses(d, "0,0,100000000,0,0\n1,0.1,0,0,0\n"))),
        Case("fuse_points: a point at x = 1e8", "|p| <= 1e6 m",
             lambda d: _child("fuse", "1e8")),
        Case("poses: UTF-8 BOM", "accepted",
             lambda d: _child("poses", _poses(d, "0,0,0,0,0\n1,0.1,0.01,0,0\n", bom=True))),
        Case("poses: duplicate frame", "refused",
             lambda d: _child("poses", _poses(d, "0,0,0,0,0\n0,0.1,0,0,0\n"))),
        Case("poses: time going back", "refused",
             lambda d: _child("poses", _poses(d, "0,0.2,0,0,0\n1,0.1,0,0,0\n"))),
        Case("simulate --time-limit inf", "<= 3600 s",
             lambda d: _cli("simulate", "paper_fig11", "--time-limit", "inf", "-o", d / "sim")),
        Case("reconstruct: PNG header says 40000x40000", "50 Mpx, 20000 px a side",
             lambda d: _cli("reconstruct", _png_bomb(d), "--calib", _rig(d), "-o", d / "r")),
        Case("reconstruct: 20000x20000 1-bit PNG", "50 Mpx, 20000 px a side",
             lambda d: _cli("reconstruct", _png_bilevel(d), "--calib", _rig(d), "-o", d / "r")),
        Case("reconstruct: '**' glob, symlink loop", "each file once",
             lambda d: _cli("reconstruct", _symlink_loop(d), "--calib", _rig(d), "-o", d / "r")),
    ]


def _big_rig(folder: Path, width: int, height: int) -> Path:
    import yaml

    path = _rig(folder)
    y = yaml.safe_load(path.read_text())
    y["image_width"], y["image_height"] = width, height
    f, cx, cy = 600.0 * width / 640, (width - 1) / 2, (height - 1) / 2
    y["camera_matrix"]["data"] = [f, 0.0, cx, 0.0, f, cy, 0.0, 0.0, 1.0]
    return _write(folder, "big_rig.yaml", yaml.safe_dump(y))


def _typed_rig(folder: Path, key: str, value: str) -> Path:
    text = _rig(folder).read_text()
    start = text.index(f"{key}:")
    end = text.find("\n", start)
    while end + 1 < len(text) and text[end + 1] == " ":     # the block's indented lines
        end = text.find("\n", end + 1)
    return _write(folder, "typed.yaml", text[:start] + f"{key}: {value}" + text[end:])


def _alias_rig(folder: Path) -> Path:
    text = _rig(folder).read_text().replace("camera_quality:", "camera_quality: &q")
    return _write(folder, "alias_rig.yaml", text + "provenance: {a: *q, b: *q, c: *q}\n")


# ---------------------------------------------------------------------------------------------
# Running the cases


def _run(case: Case, timeout_s: float) -> Outcome:
    with tempfile.TemporaryDirectory(prefix="lasercal-hostile-") as tmp:
        folder = Path(tmp)
        argv = case.build(folder)
        out, err = folder / "stdout.txt", folder / "stderr.txt"
        t0 = time.perf_counter()
        with open(out, "wb") as fo, open(err, "wb") as fe:
            proc = subprocess.Popen(argv, stdout=fo, stderr=fe, stdin=subprocess.DEVNULL,
                                    start_new_session=True)
            timer = threading.Timer(timeout_s, os.killpg, (proc.pid, signal.SIGKILL))
            timer.start()
            _, status, usage = os.wait4(proc.pid, 0)
            timer.cancel()
            proc.returncode = os.waitstatus_to_exitcode(status)
        wall = time.perf_counter() - t0
        return _classify(case, proc.returncode, out.read_text(errors="replace"),
                         err.read_text(errors="replace"), wall, usage.ru_maxrss / 1024,
                         wall >= timeout_s)


def _classify(case: Case, rc: int, stdout: str, stderr: str, wall: float, rss_mb: float,
              timed_out: bool) -> Outcome:
    call_s = None
    lines = [ln for ln in stdout.splitlines() if ln.startswith("call_s=")]
    if lines:
        call_s = float(lines[-1].removeprefix("call_s="))
    err_lines = _text_lines(stderr)
    if timed_out:
        outcome, msg = "timed out", ""
    elif rc == 0:
        done = [ln.removeprefix("result=") for ln in _text_lines(stdout)
                if not ln.startswith("call_s=")]
        outcome, msg = "finished", " / ".join(done[:3])
    elif rc == 2:
        outcome = "rejected" + (f" ({len(err_lines)} lines)" if len(err_lines) > 1 else "")
        key = [ln for ln in err_lines if ln.startswith(("error", "Invalid"))]
        msg = " / ".join(([ln for ln in err_lines if ln not in key] + key)[-2:])
    else:
        outcome, msg = f"crashed (exit {rc})", err_lines[-1] if err_lines else ""
    return Outcome(case, outcome, msg, wall, call_s, rss_mb)


def _text_lines(text: str) -> list[str]:
    """Lines of a command's output with rich's box drawing removed."""
    lines = (re.sub(r"\s+", " ", re.sub(_BOX, " ", ln)).strip() for ln in text.splitlines())
    return [ln for ln in lines if ln]


def _table(results: list[Outcome]) -> str:
    rows = [("case", "limit", "outcome", "wall s", "call s", "peak RSS MB", "message")]
    for r in results:
        msg = re.sub(r"\S*lasercal-hostile-\w+/", "", r.message)
        rows.append((r.case.name, r.case.limit, r.outcome, f"{r.wall_s:.2f}",
                     "-" if r.call_s is None else f"{r.call_s:.3f}", f"{r.peak_rss_mb:.0f}",
                     msg if len(msg) <= 170 else msg[:167] + "..."))
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]) - 1)]
    lines = []
    for j, row in enumerate(rows):
        lines.append("| " + " | ".join(c.ljust(w) for c, w in zip(row, widths, strict=False))
                     + f" | {row[-1]} |")
        if j == 0:
            lines.append("|" + "|".join("-" * (w + 2) for w in widths) + "|---|")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------
# The child side: one loader call, timed


def _child_main(kind: str, arg: str) -> int:
    from lasercal.errors import LasercalError

    t0 = time.perf_counter()
    try:
        result = _CHILD[kind](arg)
    except LasercalError as err:
        print(f"call_s={time.perf_counter() - t0:.4f}")
        print(err, file=sys.stderr)
        return 2
    print(f"call_s={time.perf_counter() - t0:.4f}")
    print(f"result={result}")
    return 0


def _child_world(path: str) -> str:
    from lasercal.io.worldfile import load_world

    return f"{len(load_world(path).cylinders)} cylinders"


def _child_rig(path: str) -> str:
    from lasercal.io.rigfile import load_rig

    cam = load_rig(path).camera
    return f"{cam.width}x{cam.height} rig"


def _child_triangulator(path: str) -> str:
    from lasercal.io.rigfile import load_laser_rig
    from lasercal.sensing.triangulate import Triangulator, plane_region

    rig = load_laser_rig(path)
    tri = Triangulator(rig)
    v0, v1, _, _ = plane_region(rig)
    p = tri(np.array([[rig.camera.width / 2, rig.camera.height * 0.6]])).p_cam
    return f"Triangulator and plane_region (rows {v0}..{v1}) built; z = {p[0, 2]:.3f} m"


def _child_poses(path: str) -> str:
    from lasercal.io.poses import read_poses

    return f"{len(read_poses(path))} poses"


def _child_fuse(far: str) -> str:
    from lasercal.io.pointcloud import fuse_points

    p = np.random.default_rng(0).normal(size=(1000, 3))
    p[0, 0] = float(far)
    return f"{len(fuse_points(p))} fused points"


_CHILD: dict[str, Callable[[str], str]] = {
    "world": _child_world, "rig": _child_rig, "triangulator": _child_triangulator,
    "poses": _child_poses, "fuse": _child_fuse}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--timeout", type=float, default=120.0, help="Seconds per case.")
    ap.add_argument("--only", default="", help="Run the cases whose name contains this.")
    ap.add_argument("--child", nargs=2, metavar=("KIND", "ARG"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        sys.exit(_child_main(*args.child))
    results = []
    for case in _cases():
        if args.only in case.name:
            results.append(_run(case, args.timeout))
            print(f"{case.name}: {results[-1].outcome} in {results[-1].wall_s:.2f} s",
                  file=sys.stderr, flush=True)
    print(_table(results))


if __name__ == "__main__":
    main()
