"""The README's soil example runs as printed (the API it shows exists and does what it says)."""

import re
from pathlib import Path

import numpy as np

README = Path(__file__).resolve().parents[1] / "README.md"


def test_the_soil_solve_example_runs():
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    (code,) = [b for b in blocks if "solve(problem" in b]
    ns: dict = {}
    exec(compile(code, "README.md", "exec"), ns)  # noqa: S102
    sol = ns["sol"]
    assert sol.velocity.shape == (2, 400, 3)  # receivers first
    v = np.asarray(sol.velocity)
    assert np.all(np.isfinite(v)) and np.abs(v).max() > 0
    np.testing.assert_allclose(sol.coords, [[10.0, 4.0, 0.0], [10.0, 8.0, 0.0]])
