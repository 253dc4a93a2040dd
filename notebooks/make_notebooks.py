"""Write the worked-example notebooks (nbformat 4 JSON, no outputs)."""
import json
import sys


def nb(cells):
    out = []
    for kind, src in cells:
        cell = {"cell_type": kind, "metadata": {}, "source": src.strip("\n").splitlines(True)}
        if kind == "code":
            cell.update(execution_count=None, outputs=[])
        out.append(cell)
    return {
        "cells": out,
        "metadata": {"kernelspec": {"display_name": "Python 3", "language": "python",
                                    "name": "python3"},
                     "language_info": {"name": "python"}},
        "nbformat": 4, "nbformat_minor": 5,
    }


forces = [
    ("markdown", """
# Wheel–rail and fastener forces (vehicle–track model)

A type-B metro car on the Hermite-beam rail on discrete fasteners, under an AAR class profile
(paper Section 2.1; equations in `docs/track.md`). Kept short (one car, 3 s) so it runs in
well under a minute on a laptop CPU; `configs/forces.toml` is the full 6-car, 10 s case
(`vtts forces configs/forces.toml --out results/forces`).
"""),
    ("code", """
import jax
import jax.numpy as jnp
import equinox as eqx
import matplotlib.pyplot as plt
import numpy as np

import vtts_jax.track as vt

cfg = vt.resolve({
    "scenario": {"speed_kmh": 60.0, "track_class": 6, "seed": 0},
    "train": {"n_cars": 1},
    "simulation": {"duration": 3.0, "stats_start": 0.5},
})
model = vt.build_model(cfg)
speed, track_class, seed = vt.scenario(cfg)
out = vt.simulate_jit(model, speed, track_class, jax.random.PRNGKey(seed))
print("static wheel load [N]:", float(out["static_wheel_load"]))
print("max / min / mean of wheel 1 [N]:", float(out["max"][0]), float(out["min"][0]),
      float(out["mean"][0]))
"""),
    ("code", """
fig, ax = plt.subplots(figsize=(8, 3))
ax.plot(out["t"], out["wheel_force"][0] / 1e3, lw=0.8)
ax.set(xlabel="t [s]", ylabel="wheel–rail force [kN]", title="wheel 1, 60 km/h, AAR class 6")
fig.tight_layout()
"""),
    ("markdown", """
## A batched sweep: speeds × track classes in one `vmap`

One compiled program runs every scenario; the dynamic force (std over time) grows with speed
and with rougher track (class 1 is the roughest, class 6 the smoothest).
"""),
    ("code", """
speeds_kmh = np.array([50.0, 80.0])
classes = np.array([1, 6])
S, C = np.meshgrid(speeds_kmh, classes, indexing="ij")
keys = jax.random.split(jax.random.PRNGKey(1), S.size)
batch = vt.simulate_batch(model, jnp.asarray(S.ravel() / 3.6), jnp.asarray(C.ravel()), keys)
std = np.asarray(batch["std"][:, 0]).reshape(S.shape)
for i, v in enumerate(speeds_kmh):
    print(f"{v:4.0f} km/h: std of the wheel force, class 1 = {std[i, 0]:7.0f} N, "
          f"class 6 = {std[i, 1]:6.0f} N")
assert std[1, 0] > std[0, 0] and std[0, 0] > std[0, 1]
"""),
    ("markdown", """
## A gradient: sensitivity of the dynamic force to the fastener stiffness

`jax.grad` runs reverse mode through the whole time-stepping scan (tests check it against
float64 central differences to 1e-4).
"""),
    ("code", """
def rms_dynamic(kf):
    m = eqx.tree_at(lambda m: m.track.fastener_stiffness, model, kf)
    res = vt.simulate_jit(m, speed, track_class, jax.random.PRNGKey(seed))
    return jnp.sqrt(jnp.mean(res["rms_dynamic"] ** 2))

kf = jnp.asarray(60e6, dtype=jnp.float32)
value, grad = jax.value_and_grad(rms_dynamic)(kf)
print(f"RMS dynamic force {float(value):.0f} N; d/dk_f = {float(grad):.3e} N per N/m "
      f"(elasticity {float(grad * kf / value):+.3f})")
"""),
]

soil = [
    ("markdown", """
# The 3D FE tunnel–soil model: a quick run

A small half model (y ≥ 0) of a tunnel in two soil layers, a downward Ricker force on the
track level, receivers on the ground surface (`configs/quickstart_soil.toml`). The same files
come from `vtts soil configs/quickstart_soil.toml --out results/quickstart_soil`. Equations and
verification: `docs/soil_mesh.md`, `docs/soil_operator.md`, `docs/soil_solver.md`,
`docs/verification_lamb.md`.
"""),
    ("code", """
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from vtts_jax.soil.cli import run_soil
from vtts_jax.soil.mesh.build import mesh_from_config, plot_section

config = Path("..") / "configs" / "quickstart_soil.toml"
if not config.exists():  # run from the repository root
    config = Path("configs") / "quickstart_soil.toml"

mesh, materials, report = mesh_from_config(str(config))
print(f"{mesh.n_elements} hex8 elements, {3 * mesh.n_nodes} unknowns")
ax = plot_section(mesh)
ax.set_title("cross-section (y, z): lining, base and soil layers")
"""),
    ("code", """
out = Path(tempfile.mkdtemp()) / "quickstart_soil"
run_soil(config, out, progress=False)
rec = np.load(out / "receivers.npz")
print(sorted(p.name for p in out.iterdir()))
print("receivers (x, y, z) [m]:\\n", rec["coords"])
"""),
    ("code", """
fig, ax = plt.subplots(figsize=(8, 4))
for i, (x, y, z) in enumerate(rec["coords"]):
    ax.plot(rec["t"], rec["acceleration"][i, :, 2], lw=0.8, label=f"y = {y:.0f} m")
ax.set(xlabel="t [s]", ylabel="vertical acceleration [m/s²]", title="ground surface")
ax.legend(fontsize=7, ncol=2)
fig.tight_layout()
peak = np.abs(rec["acceleration"][:, :, 2]).max(axis=1)
print("peak vertical acceleration per receiver [m/s²]:", np.round(peak, 6))
"""),
]

if __name__ == "__main__":
    target = sys.argv[1]
    for name, cells in (("01_wheel_rail_forces.ipynb", forces),
                        ("02_soil_quickstart.ipynb", soil)):
        with open(f"{target}/{name}", "w") as fh:
            json.dump(nb(cells), fh, indent=1)
            fh.write("\n")
