"""The worked-example notebooks run top to bottom (their code cells, in order, in one
namespace, from the notebooks/ folder as Jupyter would)."""

import json
import os
from pathlib import Path

import matplotlib
import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))


# the notebooks that run the main job and a calibration take about a minute each; what they
# call is tested in tests/response and tests/calibrate, so they run with the slow cases
HEAVY = {"03_ground_vibration.ipynb", "04_calibration.ipynb"}
PARAMS = [pytest.param(p, id=p.name, marks=[pytest.mark.slow] if p.name in HEAVY else [])
          for p in NOTEBOOKS]


@pytest.mark.parametrize("path", PARAMS)
def test_notebook_runs(path, monkeypatch):
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cells = json.loads(path.read_text())["cells"]
    code = [c for c in cells if c["cell_type"] == "code"]
    assert code, f"{path.name} has no code cells"
    monkeypatch.chdir(path.parent)
    namespace: dict = {"__name__": "__main__"}
    for i, cell in enumerate(code):
        src = "".join(cell["source"])
        exec(compile(src, f"{path.name}[cell {i}]", "exec"), namespace)  # noqa: S102
    plt.close("all")
    assert os.getcwd() == str(path.parent)


def test_there_are_notebooks():
    assert len(NOTEBOOKS) >= 2
    assert HEAVY <= {p.name for p in NOTEBOOKS}  # a renamed notebook keeps its marker
