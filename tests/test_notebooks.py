"""The example notebooks run top to bottom and draw their figures.

The notebooks are jupytext percent-format scripts (``notebooks/*.py``): the one source a person
edits, in Jupyter with jupytext or as plain text. Each is read with jupytext and executed with
nbclient in a temporary working directory (so nothing it does depends on, or writes into, the
checkout's cwd) by an ipykernel of the interpreter running the tests: ``NATIVE_KERNEL_NAME``
resolves to ipykernel's own spec, whose ``python`` command jupyter_client replaces with
``sys.executable``. The wall time of each notebook is printed (``pytest -s``) and attached as the
``notebook_seconds`` user property; it is not asserted.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
jupytext = pytest.importorskip("jupytext")
pytest.importorskip("ipykernel")
from jupyter_client.kernelspec import NATIVE_KERNEL_NAME  # noqa: E402

from tests._paths import CALIB_DATA, REPO  # noqa: E402

NB_DIR = REPO / "notebooks"
DATA = CALIB_DATA
EXPECTED = ["01_calibration.py", "02_stripe_detection.py", "03_reconstruction.py",
            "04_navigation.py"]


def _tree(folder: Path) -> set[tuple[str, int, int]]:
    return {(str(p.relative_to(folder)), p.stat().st_size, p.stat().st_mtime_ns)
            for p in folder.rglob("*") if p.is_file()}


def _without_version(text: str) -> str:
    # jupytext stamps its own version into the header it writes; that line is no content.
    return "".join(line for line in text.splitlines(keepends=True)
                   if not line.lstrip("# ").startswith("jupytext_version:"))


def _execute(nb, tmp_path: Path):
    client = nbclient.NotebookClient(nb, timeout=120, kernel_name=NATIVE_KERNEL_NAME,
                                     resources={"metadata": {"path": str(tmp_path)}})
    return client.execute()


def test_all_four_notebooks_exist():
    assert sorted(p.name for p in NB_DIR.glob("*.py")) == EXPECTED


@pytest.mark.parametrize("name", EXPECTED)
def test_notebook_is_a_canonical_percent_script(name):
    """Jupyter with jupytext opens it as a notebook, and saving it there rewrites nothing."""
    path = NB_DIR / name
    text = path.read_text(encoding="utf-8")
    compile(text, str(path), "exec")  # valid Python: magics are commented out
    nb = jupytext.reads(text, fmt="py:percent")
    nbformat.validate(nb)
    meta = nb.metadata
    assert meta["jupytext"]["text_representation"]["format_name"] == "percent", (
        f"{name}: no jupytext header naming the percent format")
    assert meta["kernelspec"]["name"] == "python3"
    assert _without_version(jupytext.writes(nb, fmt="py:percent")) == _without_version(text), (
        f"{name} is not in jupytext's own form: run `jupytext --to py:percent {name}` on it")


@pytest.mark.parametrize("name", EXPECTED)
def test_notebook_starts_with_a_markdown_overview(name):
    nb = jupytext.read(NB_DIR / name)
    first = nb.cells[0]
    assert first.cell_type == "markdown" and first.source.startswith("# ")
    assert "eq" in first.source, f"{name}: the overview should name the paper's equations"


def test_kernel_is_the_running_interpreter(tmp_path):
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(
        "import sys, lasercal; print(sys.executable); print(lasercal.__file__)")])
    _execute(nb, tmp_path)
    out = nb.cells[0].outputs[0].text.split()
    assert Path(out[0]).resolve() == Path(sys.executable).resolve()
    import lasercal

    assert Path(out[1]).resolve() == Path(lasercal.__file__).resolve()


@pytest.mark.parametrize("name", EXPECTED)
def test_notebook_runs_and_draws(name, tmp_path, record_property):
    nb = jupytext.read(NB_DIR / name)
    before = _tree(DATA)
    t0 = time.perf_counter()
    _execute(nb, tmp_path)  # raises CellExecutionError naming the cell on any exception
    seconds = time.perf_counter() - t0
    record_property("notebook_seconds", round(seconds, 1))
    print(f"\n{name}: executed in {seconds:.1f} s")
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    n_png = sum("image/png" in o.get("data", {}) for o in outputs)
    assert n_png >= 2, f"{name}: expected its figures as inline PNGs, got {n_png}"
    # Nothing was written into the bundled data (e.g. a corner cache) or the working directory.
    assert _tree(DATA) == before
    assert list(tmp_path.iterdir()) == []
