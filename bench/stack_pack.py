#!/usr/bin/env python3
"""Stacks COPIES of a LAMMPS data file of spheres (atom_style sphere, with Velocities)
vertically, each copy 1.5 d above the top of the one below: a column COPIES times as
tall and as many particles, for the N-scaling benchmark (bench/n_scaling.sh). The copies
above the first fall freely at first; for the few thousand steps of a benchmark they do
not reach the copy below (a 1.5 d gap takes about 1.7 tau, 17,000 steps at dt = 1e-4).
usage: stack_pack.py IN.data COPIES OUT.data"""
import sys

src, copies, out = sys.argv[1], int(sys.argv[2]), sys.argv[3]
lines = open(src).read().split("\n")
atoms, vels, header = [], [], []
section = None
for line in lines:
    s = line.strip()
    if s.startswith("Atoms"):
        section = "atoms"
        continue
    if s.startswith("Velocities"):
        section = "velocities"
        continue
    if not s:
        continue
    if section is None:
        header.append(s)
    elif section == "atoms":
        atoms.append(s.split())
    else:
        vels.append(s.split())
n = len(atoms)
ztop = max(float(a[6]) + 0.5 * float(a[2]) for a in atoms)
dz = ztop + 1.5
xlo = next(h for h in header if h.endswith("xlo xhi"))
ylo = next(h for h in header if h.endswith("ylo yhi"))
with open(out, "w") as o:
    o.write(f"{copies} copies of {src} stacked {dz} d apart\n\n{n * copies} atoms\n1 atom types\n\n")
    o.write(f"{xlo}\n{ylo}\n0 {dz * copies + 1.0} zlo zhi\n\nAtoms # sphere\n\n")
    for k in range(copies):
        for a in atoms:
            b = list(a)
            b[0] = str(int(a[0]) + k * n)
            b[6] = repr(float(a[6]) + k * dz)
            o.write(" ".join(b[:7]) + "\n")
    o.write("\nVelocities\n\n")
    for k in range(copies):
        for v in vels:
            o.write(" ".join([str(int(v[0]) + k * n)] + v[1:]) + "\n")
print(f"{n * copies} spheres, column {dz * copies:.1f} d tall: {out}")
