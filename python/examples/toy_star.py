"""A toy star driven from Python: load the presentation's case 2, step it as `sph run` would,
watch it settle, compare with the analytic profile, and write a snapshot for ParaView.

    PYTHONPATH=build/python /usr/bin/python3 python/examples/toy_star.py
"""
import math
import os

import numpy as np

import sph

out = os.path.join("output", "python")
os.makedirs(out, exist_ok=True)

star = sph.load("scenes/toy_star_case2.toml", ["star.particles=400"])
print(f"{star.name}: {len(star)} particles in {star.dimension}D, h = {star.h:.4g}")
while not star.finished:
    star.advance(steps=100)
    e = star.energies()
    print(f"  step {star.steps:4d}  t = {star.time:6.2f}  kinetic energy {e['kinetic']:.3e}")

# The analytic equilibrium rho(r) = (lambda / (2k(1+n)) (R^2 - r^2))^n, n = 1 (Monaghan & Price 2006),
# whose lambda makes the profile hold the mass M: in 2D, lambda = 2k(1+n)/R^2 (M(1+n)/(pi R^2))^(1/n).
M, R, k, n = 2.0, 0.75, 0.1, 1.0
lam = 2.0 * k * (1.0 + n) / R**2 * (M * (1.0 + n) / (math.pi * R**2)) ** (1.0 / n)
r = np.linalg.norm(star.x, axis=1)
inside = r < 0.8 * R
exact = lam / (4.0 * k) * (R**2 - r[inside] ** 2)
error = np.abs(star.rho[inside] - exact).sum() / exact.sum()
print(f"density L1 error (r < 0.8 R): {100 * error:.2f}%")
star.write_vtk(os.path.join(out, "toy_star_from_python.vtu"))
print("snapshot:", os.path.join(out, "toy_star_from_python.vtu"))
