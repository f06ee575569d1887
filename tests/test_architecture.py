import importlib
import pkgutil
import subprocess
import sys

import lasercal

CORE = ("camera", "laser_plane", "frames", "rig", "scene", "errors")
EDGES = ("open3d", "matplotlib", "typer", "yaml", "rosbags", "dask", "distributed")


def test_core_does_not_import_edges():
    # the core never imports an edge: importing it must stay light
    code = (f"import sys, {', '.join('lasercal.' + m for m in CORE)};"
            f"print(','.join(m for m in {EDGES!r} if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def _modules():
    for info in pkgutil.walk_packages(lasercal.__path__, "lasercal."):
        if ".cli" in info.name or "__main__" in info.name:
            continue
        yield info


def test_nothing_imports_the_cli():
    import pathlib

    root = pathlib.Path(lasercal.__file__).parent
    offenders = [str(p.relative_to(root)) for p in root.rglob("*.py")
                 if "cli" not in p.parts and p.name != "__main__.py"
                 and "lasercal.cli" in p.read_text()]
    assert offenders == []


def test_every_module_lists_its_public_names():
    for info in _modules():
        if info.ispkg and not _has_code(info.name):
            continue
        assert hasattr(importlib.import_module(info.name), "__all__"), f"{info.name}: no __all__"


def _has_code(name: str) -> bool:
    mod = importlib.import_module(name)
    return any(not n.startswith("_") and getattr(getattr(mod, n), "__module__", "") == name
               for n in dir(mod))


def test_public_names_are_defined_once():
    # a name public in two modules is two things a reader must tell apart; a package's
    # re-export of its own modules' names is the same object and allowed
    owner: dict[str, str] = {}
    for info in _modules():
        mod = importlib.import_module(info.name)
        for name in getattr(mod, "__all__", []):
            obj = getattr(mod, name)
            if name in owner:
                other = getattr(importlib.import_module(owner[name]), name)
                assert obj is other, f"{name} is public in {owner[name]} and {info.name}"
            else:
                owner[name] = info.name


def test_package_exports_resolve_to_their_modules():
    for name, module in lasercal._EXPORTS.items():
        mod = importlib.import_module(f"lasercal.{module}")
        assert name in mod.__all__, f"lasercal.{name}: not in lasercal.{module}.__all__"
        assert getattr(lasercal, name) is getattr(mod, name)
    # a short list of nouns, none of them bare verbs
    assert len(lasercal._EXPORTS) <= 50
    assert not {"load", "save", "run", "summary", "HEADER", "dumps", "loads"} & set(dir(lasercal))
    # a re-export must not hide a subpackage or module
    top = {info.name.split(".")[1] for info in _modules()}
    assert not top & set(lasercal._EXPORTS)
