"""The notebooks in notebooks/ run top to bottom, and are stored with their outputs.

Each notebook is executed with nbclient from the notebooks/ folder (its working directory), on a
kernel that runs this interpreter (``sys.executable``), so the test does not depend on which
Jupyter kernel specs the machine happens to have. Any cell error fails the test with the cell
and its traceback. The notebooks use small configurations (spp 16, 3,600 photoreceptors) and take
seconds each on a CPU.
"""

from __future__ import annotations

import base64
import json
import sys
import time
from pathlib import Path

import nbformat
import pytest
from jupyter_client import KernelManager
from jupyter_client.kernelspec import KernelSpecManager
from nbclient import NotebookClient
from nbclient.exceptions import CellExecutionError

NOTEBOOKS_DIR = Path(__file__).resolve().parent.parent / "notebooks"
NOTEBOOKS = sorted(NOTEBOOKS_DIR.glob("*.ipynb"))
CELL_TIMEOUT_S = 300
KERNEL_NAME = "biolab-test-python"
MAX_STORED_BYTES = 2_000_000


def test_notebooks_exist():
    names = [p.name for p in NOTEBOOKS]
    assert "01_retina_layouts.ipynb" in names and "02_seeing.ipynb" in names, names


@pytest.fixture
def kernel_manager(tmp_path, monkeypatch):
    """A kernel manager for a private kernel spec that runs this interpreter's ipykernel."""
    spec_dir = tmp_path / "kernels" / KERNEL_NAME
    spec_dir.mkdir(parents=True)
    (spec_dir / "kernel.json").write_text(json.dumps({
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "biolab test kernel", "language": "python"}))
    # Keep the kernel away from the user's IPython profile (startup scripts) and put its
    # connection file somewhere writable even on a fresh machine.
    monkeypatch.setenv("IPYTHONDIR", str(tmp_path / "ipython"))
    monkeypatch.setenv("JUPYTER_RUNTIME_DIR", str(tmp_path / "runtime"))
    specs = KernelSpecManager(kernel_dirs=[str(tmp_path / "kernels")], ensure_native_kernel=False)
    km = KernelManager(kernel_name=KERNEL_NAME, kernel_spec_manager=specs)
    yield km
    # nbclient leaves a kernel it did not start running; stop it with the test.
    if km.has_kernel:
        km.shutdown_kernel(now=True)


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs(path, kernel_manager):
    nb = nbformat.read(path, as_version=4)
    client = NotebookClient(nb, km=kernel_manager, timeout=CELL_TIMEOUT_S, allow_errors=False,
                            resources={"metadata": {"path": str(NOTEBOOKS_DIR)}})
    start = time.perf_counter()
    try:
        client.execute()
    except CellExecutionError as exc:
        pytest.fail(f"{path.name} failed:\n{exc}", pytrace=False)
    elapsed = time.perf_counter() - start
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs if o.output_type == "error"]
    assert not errors, f"{path.name}: {errors[0].ename}: {errors[0].evalue}"
    print(f"{path.name}: {elapsed:.1f} s")


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_is_stored_with_outputs(path):
    """The stored notebook shows its pictures without running, and stays small."""
    assert path.stat().st_size < MAX_STORED_BYTES, f"{path.name} is {path.stat().st_size:,} bytes"
    nb = nbformat.read(path, as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code and all(c.execution_count is not None for c in code), \
        f"{path.name} is stored unexecuted; execute it in place with nbclient before committing"
    images = [o["data"]["image/png"] for c in code for o in c.outputs if "image/png" in o.get("data", {})]
    assert images, f"{path.name} is stored without pictures"
    assert all(base64.b64decode(png)[:8] == b"\x89PNG\r\n\x1a\n" for png in images)
    assert not [o for c in code for o in c.outputs if o.output_type == "error"], \
        f"{path.name} is stored with an error output"
