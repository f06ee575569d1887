import subprocess
import sys


def test_core_does_not_import_edges():
    # STYLE: the core never imports open3d, matplotlib or typer; importing it must stay light.
    code = ("import sys, lasercal.laser_plane, lasercal.camera, lasercal.frames, lasercal.scene;"
            "print(','.join(m for m in ('open3d', 'matplotlib', 'typer') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""
