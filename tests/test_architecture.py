import subprocess
import sys


def test_core_does_not_import_edges():
    # STYLE: the core never imports open3d, matplotlib or typer; importing it must stay light.
    code = ("import sys, lasercal.laser_plane, lasercal.camera, lasercal.frames, lasercal.scene;"
            "print(','.join(m for m in ('open3d', 'matplotlib', 'typer') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def _modules():
    import pkgutil

    import lasercal

    for info in pkgutil.walk_packages(lasercal.__path__, "lasercal."):
        # packages re-export their modules' names; cli and plots are edges, not API
        if info.ispkg or ".cli" in info.name or ".plots" in info.name or "__main__" in info.name:
            continue
        yield info.name


def test_package_reexports_every_public_name_from_its_module():
    import importlib

    import lasercal

    defined = {}
    for name in _modules():
        mod = importlib.import_module(name)
        for public in getattr(mod, "__all__", []):
            assert public not in defined, f"{public} is public in {defined.get(public)} and {name}"
            defined[public] = name.removeprefix("lasercal.")
    exported = dict(lasercal._EXPORTS)
    assert exported == {k: v for k, v in defined.items() if k in exported}
    # only a top-level module can be hidden by a name of the package
    modules = {name.split(".")[1] for name in _modules()}
    assert not modules & set(exported), "a re-export would hide a module"
    missing = sorted(set(defined) - set(exported) - modules)
    assert missing == [], f"add to lasercal/__init__.py: {missing}"
    assert lasercal.LaserPlane is importlib.import_module("lasercal.laser_plane").LaserPlane


def test_every_module_lists_its_public_names():
    import importlib

    for name in _modules():
        assert hasattr(importlib.import_module(name), "__all__"), f"{name} has no __all__"
