"""Points per wavelength of the order-N spectral element and of hex8, measured (issue 23).

A long box along x with a one-element square cross-section (cube elements of size h), and a
plane shear (S) or compression (P) wave along x with k = 2 pi / lambda:

* P: ``u_x = sin(k x)``, omega = cp k: zero normal displacement on every face (rollers all
  round), zero tangential traction;
* S: ``u_z = cos(k x)``, omega = cs k: rollers on the x and y faces, and on the z faces the
  tangential components (u_x, u_y) fixed, u_z free (a valid homogeneous constraint set of
  which this is an exact mode).

The box is ``m`` whole wavelengths long, ``m`` the smallest with an integer number of elements
(h = N lambda / G). The discrete frequency is the Rayleigh quotient ``sqrt(u K u / u M u)`` of
the nodal interpolant of the exact mode (float64; K u from the production matrix-free
operators: ``sem_extruded.make_internal_force`` + GLL lumped mass for N >= 2, the
incompatible-modes hex8 ``operator.make_internal_force`` + its lumped mass for N = 1). The
constraint set enters only by admitting u, so no mask is needed. As a check the same is done by
Rayleigh-Ritz in the subspace of fields uniform over the cross-section (one component, one
column per x node plane; a generalised eigenproblem of at most ~100 unknowns): the eigenvalue
whose eigenvector overlaps most with the interpolant. The two agree where the interpolant is
good (the quotient's error is the square of the eigenvector's) and part at coarse G, where
the interpolant carries a visible share of the optical branch (the quotient is then too
high). The phase errors and the rule use the Ritz value, the discrete eigenvalue: the
subspace is invariant under the constrained M^-1 K (``subspace_leak``, the force outside it
off the constrained dofs, is at round-off), so it is the acoustic branch's omega_h(k) that a
propagating wave follows; the quotient's values are kept in the JSON.

G = N * (elements per wavelength) is the number of points per wavelength. Phase error after
travelling n wavelengths: ``2 pi n |omega_h / omega - 1|`` [rad], reported in degrees.

Time stepping (leapfrog) is reported separately: ``omega_d = (2/dt) asin(omega_h dt / 2)``
with dt = 0.9 of the stable step of a 3 x 3 x 3 box of cube elements of the same h (no
constraints): hex8 the production element bound ``operator.stable_time_step``, N >= 2 the
power iteration of ``sem_system.sem_stable_step``. This depends on cp / cs (here 2,
nu = 1/3): dt is set by cp, so at equal G per its own wavelength the S wave has the smaller
omega dt (its h is smaller by cs / cp).
The leapfrog error is a phase lead (omega_d > omega_h); the lumped-mass spatial error of hex8
is a lag, so the two partly cancel; the signed total is reported.

Only propagation along an element axis is measured (hex8's lumped-mass error is largest there
for the S wave; oblique directions are not in the table).

Usage (a few minutes on 2 shared cores; writes benchmarks/results/sem_dispersion.json):

    python benchmarks/sem_dispersion.py
    python benchmarks/sem_dispersion.py --orders 1 2 4 --g-max 10   # quicker
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from vtts_jax.soil.fem import operator as hex8
from vtts_jax.soil.fem import sem_system as ss
from vtts_jax.soil.fem.materials import MaterialTable
from vtts_jax.soil.fem.sem_extruded import ExtrudedSem, lumped_mass, make_internal_force
from vtts_jax.soil.mesh.types import box_mesh

CP, CS, RHO = 300.0, 150.0, 1800.0
LAMBDA = 1.0  # wavelength [m] (the errors are scale free)
OUT = Path(__file__).resolve().parent / "results" / "sem_dispersion.json"
TARGET_DEG = 5.0  # the phase-error target over 30 wavelengths
N_WAVELENGTHS = (10, 30)


def _materials():
    return MaterialTable.from_velocities(("soil",), [CP], [CS], [RHO], [0.0])


def _hex8_parts(mesh):
    """(element stiffness, lumped mass, rho per section quad) of the hex8 mesh."""
    lam, mu = _materials().lame()
    rho = np.asarray(_materials().density)
    q = jnp.asarray(mesh.section_material)
    ke = hex8.section_stiffness(mesh, jnp.asarray(lam)[q], jnp.asarray(mu)[q])
    return ke, hex8.lumped_mass(mesh, jnp.asarray(rho)[q]), jnp.asarray(rho)[q]


def _model(order: int, mesh):
    """(f(u) = K u, mass (n2, nxn), x_nodes, field_shape) in float64 for the mesh."""
    lam, mu = _materials().lame()
    rho = np.asarray(_materials().density)
    if order == 1:
        ke, mass, _ = _hex8_parts(mesh)
        f8 = hex8.make_internal_force(mesh, jnp.float64)
        return (lambda u: f8(u, ke)), np.asarray(mass), np.asarray(mesh.x_nodes), \
            mesh.field_shape, mesh.section_nodes
    sem = ExtrudedSem.from_extruded(mesh, order)
    q = np.asarray(sem.section_material)
    lam_q = jnp.asarray(np.asarray(lam)[q], jnp.float64)
    mu_q = jnp.asarray(np.asarray(mu)[q], jnp.float64)
    mass = lumped_mass(sem, jnp.asarray(rho[q], jnp.float64))
    f = make_internal_force(sem, jnp.float64)
    return (lambda u: f(u, lam_q, mu_q)), np.asarray(mass), np.asarray(sem.x_nodes), \
        sem.field_shape, sem.section_nodes


def _case(order: int, g: int):
    """Signed omega_h / omega - 1 for the S and P modes, Rayleigh quotient and Ritz check."""
    epw = g / order  # elements per wavelength
    m = order // math.gcd(g, order)  # wavelengths in the box
    nx = g * m // order
    h = LAMBDA / epw
    mesh = box_mesh(m * LAMBDA, h, h, h)
    assert mesh.n_x_nodes - 1 == nx, (mesh.n_x_nodes, nx)
    f, mass, x, shape, sec = _model(order, mesh)
    k = 2.0 * np.pi / LAMBDA
    nxn = shape[2]
    out = {"elements_per_wavelength": epw, "n_wavelengths_in_box": m, "n_elements_x": nx,
           "h_m": h, "n_dofs": int(np.prod(shape))}
    fk = jax.jit(jax.vmap(f))
    for kind, comp, c, prof in (("S", 2, CS, np.cos(k * x)), ("P", 0, CP, np.sin(k * x))):
        omega = c * k
        u = np.zeros(shape)
        u[comp] = prof[None, :]
        ku = np.asarray(fk(jnp.asarray(u[None])))[0]
        m_u = np.sum(mass[None] * u * u)
        err_rq = math.sqrt(np.sum(u * ku) / m_u) / omega - 1.0
        # Rayleigh-Ritz in the cross-section-uniform fields of component comp
        cols = np.arange(nxn) if kind == "S" else np.arange(1, nxn - 1)  # P: u_x = 0 at ends
        basis = np.zeros((len(cols),) + tuple(shape))
        basis[np.arange(len(cols)), comp, :, cols] = 1.0
        kb = np.asarray(fk(jnp.asarray(basis)))[:, comp]  # (nc, n2, nxn)
        k1 = kb.sum(axis=1)[:, cols]  # (nc, nc): e_j . K e_i
        k1 = 0.5 * (k1 + k1.T)
        m1 = mass.sum(axis=0)[cols]
        s = 1.0 / np.sqrt(m1)
        w2, vec = np.linalg.eigh(k1 * s[:, None] * s[None, :])
        target = np.sqrt(m1) * prof[cols]  # the interpolant in the symmetric form
        j = int(np.argmax(np.abs(vec.T @ target)))
        err_ritz = math.sqrt(max(w2[j], 0.0)) / omega - 1.0
        overlap = float(abs(vec[:, j] @ target) / np.linalg.norm(target))
        # invariance of the subspace under the constrained M^-1 K (then Ritz = the discrete
        # eigenvalue): the force outside component comp, off the constrained faces
        yz = np.asarray(sec)
        free = np.ones((3, len(yz), nxn), bool)
        on_x = np.zeros(nxn, bool)
        on_x[[0, -1]] = True
        on_y = np.isclose(np.abs(yz[:, 0]), 0.5 * h)
        on_z = np.isclose(yz[:, 1], -h) | np.isclose(yz[:, 1], 0.0)
        free[0][:, on_x] = False
        free[1][on_y] = False
        if kind == "S":
            free[0][on_z] = free[1][on_z] = False
        else:
            free[2][on_z] = False
        kfull = np.asarray(fk(jnp.asarray(basis)))
        off = np.where(free[None], kfull, 0.0)
        off[:, comp] = 0.0
        leak = float(np.linalg.norm(off) / np.linalg.norm(kfull))
        out[kind] = {"err_rayleigh": err_rq, "err_ritz": err_ritz, "ritz_overlap": overlap,
                     "subspace_leak": leak}
    return out


def _courant(order: int) -> float:
    """cp dt_stable / h of a 3 x 3 x 3 box of unit cubes (no constraints)."""
    mesh = box_mesh(3.0, 3.0, 3.0, 1.0)
    if order == 1:
        dt = hex8.stable_time_step(mesh, *_hex8_parts(mesh))
    else:
        sem = ExtrudedSem.from_extruded(mesh, order)
        _, system = ss.sem_problem_parts(sem, _materials(), jnp.float64)
        _, dt = ss.sem_stable_step(sem, system)
    return CP * dt / 1.0


def _first_below(gs, phase_deg, target):
    """Smallest G of the list from which on every larger G is below target (None if none)."""
    best = None
    for g, p in sorted(zip(gs, phase_deg, strict=True), reverse=True):
        if p < target:
            best = g
        else:
            break
    return best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--orders", type=int, nargs="+", default=[1, 2, 3, 4, 5, 6])
    ap.add_argument("--g-min", type=int, default=3)
    ap.add_argument("--g-max", type=int, default=15)
    ap.add_argument("--hex8-extra-g", type=int, nargs="*", default=[20, 30, 40, 50, 60, 70])
    ap.add_argument("--dt-factor", type=float, default=0.9)
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    load0 = os.getloadavg()
    results = {}
    with jax.enable_x64(True):
        for n in args.orders:
            courant = _courant(n)
            per_g = {}
            gs_n = list(range(max(args.g_min, 1), args.g_max + 1))
            if n == 1:  # hex8 converges slowly: extend to where it meets the target
                gs_n += [g for g in args.hex8_extra_g if g > args.g_max]
            for g in gs_n:
                r = _case(n, g)
                for kind, c in (("S", CS), ("P", CP)):
                    e = r[kind]["err_ritz"]  # the discrete eigenvalue (see the docstring)
                    # omega_h dt / 2 with dt = f * courant * h / cp
                    omega_h = (1.0 + e) * c * 2.0 * np.pi / LAMBDA
                    dt = args.dt_factor * courant * r["h_m"] / CP
                    x = 0.5 * omega_h * dt
                    omega_d = (2.0 / dt) * math.asin(x) if x < 1.0 else float("nan")
                    r[kind]["err_time_only"] = omega_d / omega_h - 1.0
                    r[kind]["err_total_leapfrog"] = omega_d / (c * 2.0 * np.pi / LAMBDA) - 1.0
                    for nw in N_WAVELENGTHS:
                        r[kind][f"phase_deg_{nw}wl"] = math.degrees(2 * math.pi * nw * abs(e))
                        r[kind][f"phase_deg_{nw}wl_rayleigh"] = math.degrees(
                            2 * math.pi * nw * abs(r[kind]["err_rayleigh"]))
                        r[kind][f"phase_deg_{nw}wl_with_leapfrog"] = math.degrees(
                            2 * math.pi * nw * abs(r[kind]["err_total_leapfrog"]))
                per_g[str(g)] = r
                print(f"N={n} G={g:2d} epw={r['elements_per_wavelength']:.3f}  "
                      f"S {r['S']['err_rayleigh']:+.3e} (ritz {r['S']['err_ritz']:+.3e}) "
                      f"30wl {r['S']['phase_deg_30wl']:8.3f} deg | "
                      f"P {r['P']['err_rayleigh']:+.3e} (ritz {r['P']['err_ritz']:+.3e}) "
                      f"leak {max(r['S']['subspace_leak'], r['P']['subspace_leak']):.1e} | "
                      "S+leapfrog "
                      f"{r['S']['err_total_leapfrog']:+.3e}", flush=True)
            gs = [int(g) for g in per_g]
            rule = {}
            for key in ("phase_deg_30wl", "phase_deg_30wl_with_leapfrog"):
                gmin = _first_below(gs, [per_g[str(g)]["S"][key] for g in gs], TARGET_DEG)
                rule[key] = {"min_G": gmin,
                             "elements_per_S_wavelength": None if gmin is None else gmin / n}
            results[str(n)] = {"courant_cp_dt_over_h": courant, "per_G": per_g,
                               "rule_S_5deg_30wl": rule}
    doc = {
        "command": "python " + " ".join([sys.argv[0]] + (argv if argv is not None
                                                         else sys.argv[1:])),
        "machine": f"{platform.node()} {platform.processor() or platform.machine()}, "
                   f"{os.cpu_count()} cpus, load {load0[0]:.1f} -> {os.getloadavg()[0]:.1f}; "
                   "shared CPU, float64 (accuracy only, timings not meaningful)",
        "materials": {"cp": CP, "cs": CS, "rho": RHO},
        "wall_s": time.perf_counter() - t0,
        "dt_factor": args.dt_factor,
        "target": f"S phase error over 30 wavelengths < {TARGET_DEG} deg",
        "orders": results,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=1))
    print(f"\nwrote {args.out} ({doc['wall_s']:.0f} s)")
    print("\nrule (S, 30 wavelengths < 5 deg): N, min G, elements per S wavelength "
          "[spatial only | with leapfrog at 0.9 dt]")
    for n, r in results.items():
        a, b = r["rule_S_5deg_30wl"].values()
        print(f"  N={n}: G >= {a['min_G']} ({a['elements_per_S_wavelength']}) | "
              f"G >= {b['min_G']} ({b['elements_per_S_wavelength']}); "
              f"cp dt/h = {r['courant_cp_dt_over_h']:.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
