"""The example notebooks run top to bottom, draw their figures, and are committed clean.

Each notebook is executed with nbclient in a temporary working directory (so nothing it does
depends on, or writes into, the checkout's cwd) by an ipykernel of the interpreter running the
tests: ``NATIVE_KERNEL_NAME`` resolves to ipykernel's own spec, whose ``python`` command
jupyter_client replaces with ``sys.executable``. The wall time of each notebook is printed
(``pytest -s``) and attached as the ``notebook_seconds`` user property; it is not asserted.
"""

from __future__ import annotations

import importlib.util
import sys
import time
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")
from jupyter_client.kernelspec import NATIVE_KERNEL_NAME  # noqa: E402

from tests._paths import CALIB_DATA, REPO  # noqa: E402

NB_DIR = REPO / "notebooks"
DATA = CALIB_DATA
NOTEBOOKS = sorted(NB_DIR.glob("*.ipynb"))
EXPECTED = ["01_calibration.ipynb", "02_stripe_detection.ipynb", "03_reconstruction.ipynb",
            "04_navigation.ipynb"]


def _tree(folder: Path) -> set[tuple[str, int, int]]:
    return {(str(p.relative_to(folder)), p.stat().st_size, p.stat().st_mtime_ns)
            for p in folder.rglob("*") if p.is_file()}


def _load_builder():
    spec = importlib.util.spec_from_file_location("_nb_build", NB_DIR / "_build.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _execute(nb, tmp_path: Path):
    client = nbclient.NotebookClient(nb, timeout=120, kernel_name=NATIVE_KERNEL_NAME,
                                     resources={"metadata": {"path": str(tmp_path)}})
    return client.execute()


def test_all_four_notebooks_exist():
    assert [p.name for p in NOTEBOOKS] == EXPECTED


@pytest.mark.parametrize("name", EXPECTED)
def test_committed_notebook_is_clean_and_matches_the_builder(name):
    """No outputs or execution counts in git, and the file is what _build.py writes."""
    path = NB_DIR / name
    nb = nbformat.read(path, as_version=4)
    nbformat.validate(nb)
    for cell in nb.cells:
        if cell.cell_type == "code":
            assert cell.outputs == [], f"{name}: a cell has outputs; re-run notebooks/_build.py"
            assert cell.execution_count is None, f"{name}: execution counts are committed"
    # Compared cell by cell (not as text): a newer nbformat may serialise differently.
    built = _load_builder().build(name)
    assert [(c.cell_type, c.source) for c in nb.cells] == \
        [(c.cell_type, c.source) for c in built.cells], (
            f"{name} differs from notebooks/_build.py: edit _build.py and re-run it")


@pytest.mark.parametrize("name", EXPECTED)
def test_notebook_starts_with_a_markdown_overview(name):
    nb = nbformat.read(NB_DIR / name, as_version=4)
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
    nb = nbformat.read(NB_DIR / name, as_version=4)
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
