#!/usr/bin/env python3
"""A homogeneous disc canopy as a leaf-cloud file (docs/canopy.md "Homogeneous disc canopies"):
discs of radius 5 cm with uniformly random orientations (a spherical leaf-angle distribution, the
front face random) whose centres fill a 0.2–2.2 m layer over a periodic 10 m cell, as many as
LAI × cell area / disc area. Used by tools/canopy_fluxes.sh and tools/canopy_approximation.sh.

Usage: python3 tools/disc_canopy.py OUT.txt LAI [SEED]
"""
import math
import random
import sys

path, lai = sys.argv[1], float(sys.argv[2])
seed = int(sys.argv[3]) if len(sys.argv) > 3 else 1
side, r = 10.0, 0.05
n = round(lai * side * side / (math.pi * r * r))
rng = random.Random(seed)
with open(path, "w") as f:
    f.write("# radius x y z nx ny nz (Y up)\n")
    for _ in range(n):
        h = side / 2 - r
        x, z, y = rng.uniform(-h, h), rng.uniform(-h, h), rng.uniform(0.2, 2.2)
        # Uniform on the sphere (a spherical leaf-angle distribution), front face random.
        c = rng.uniform(-1, 1); p = rng.uniform(0, 2 * math.pi); s = math.sqrt(1 - c * c)
        f.write(f"{r} {x:.6f} {y:.6f} {z:.6f} {s*math.cos(p):.6f} {c:.6f} {s*math.sin(p):.6f}\n")
