"""A dam break driven from Python, with two things a script adds: a force (a steady wind
blowing on the water near the surface) and an emitter (a jet of particles poured in above the
column for the first 0.05 s). An emitter must leave room: a new row goes where the previous one
has moved away from (one row per dp / speed seconds); placed against a wall, where the jet slows,
the rows would overlap and the run would stop as unstable.

    PYTHONPATH=build/python /usr/bin/python3 python/examples/dam_break.py
"""
import os

import numpy as np

import sph

out = os.path.join("output", "python")
os.makedirs(out, exist_ok=True)

sim = sph.load("scenes/dam_break_2d.toml", ["water.dp=0.0028575", "time.end=0.15"])
dp = 0.0028575
print(f"{sim.name}: {len(sim)} particles (water and walls)")


def wind(t, x, v):
    """A push of 2 m/s^2 along x on the water above half the column's height."""
    a = np.zeros_like(x)
    a[x[:, 1] > 0.057, 0] = 2.0
    return a


sim.add_force(wind)
next_pour = 0.0
while not sim.finished:
    if sim.time < 0.05 and sim.time >= next_pour:
        # A row of four particles 2 cm from the left wall above the column, moving right at 1 m/s.
        y = 0.125 + dp * np.arange(4)
        x = np.column_stack([np.full(4, 0.02), y])
        sim.add_particles(x, v=np.tile([1.0, 0.0], (4, 1)), mass=1000.0 * dp**2, density=1000.0)
        next_pour = sim.time + dp / 1.0
    sim.step()

fluid = sim.kind == 0
print(f"t = {sim.time:.3f}: {fluid.sum()} water particles, front at x = {sim.x[fluid, 0].max():.4f} m")
sim.write_vtk(os.path.join(out, "dam_break_from_python.vtu"))
print("snapshot:", os.path.join(out, "dam_break_from_python.vtu"))
