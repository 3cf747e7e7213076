#!/usr/bin/env python3
"""Writes the common start of the wall-mobilization cross-check from a granpack snapshot:
  START.h5    the snapshot without its contacts (granpack's `load` starts with no history)
  START.data  the same particles for LIGGGHTS (atom_style granular; frozen ones as type 2)
usage: prepare.py SNAPSHOT.h5 OUTDIR"""
import math
import shutil
import sys

import h5py
import numpy as np

src, out = sys.argv[1], sys.argv[2]
start_h5 = f"{out}/start.h5"
shutil.copyfile(src, start_h5)
with h5py.File(start_h5, "r+") as f:
    for name in list(f["contacts"].keys()):
        shape = (0,) + f["contacts"][name].shape[1:]
        dtype = f["contacts"][name].dtype
        del f["contacts"][name]
        f["contacts"].create_dataset(name, shape=shape, dtype=dtype)
    f.attrs["contacts"] = np.int64(0)
    # Every particle at rest: both codes start from the same state, no velocity, no history.
    for name in ("velocity", "angular_velocity"):
        f["particles"][name][...] = 0.0
    ids = f["particles/id"][:]
    x = f["particles/position"][:]
    d = f["particles/diameter"][:]
    m = f["particles/mass"][:]
    frozen = f["particles/frozen"][:]
    R = float(f.attrs["container_radius"])

density = m / (math.pi / 6.0 * d**3)
with open(f"{out}/start.data", "w") as o:
    o.write("granpack snapshot %s for LIGGGHTS (frozen particles as type 2)\n\n" % src)
    o.write("%d atoms\n2 atom types\n\n" % len(ids))
    o.write("%.17g %.17g xlo xhi\n%.17g %.17g ylo yhi\n%.17g %.17g zlo zhi\n\n" %
            (-R - 0.5, R + 0.5, -R - 0.5, R + 0.5, -0.5, float(x[:, 2].max()) + 20.0))
    o.write("Atoms\n\n")
    for k in range(len(ids)):
        o.write("%d %d %.17g %.17g %.17g %.17g %.17g\n" %
                (ids[k], 2 if frozen[k] else 1, d[k], density[k], x[k, 0], x[k, 1], x[k, 2]))
print(f"{len(ids)} particles ({int(frozen.sum())} frozen), R = {R}: {start_h5}, {out}/start.data")
