#!/usr/bin/env python3
"""Redraw the vertical stress profile of a measured pack from its snapshot and report.

    python3 docs/examples/stress_profile.py runs/demo/snapshots/final.h5 \
        runs/demo/report/final/report.json stress.png

Reads the particles with h5py (the datasets and their units are in docs/FORMATS.md),
prints what the snapshot holds, and plots sigma_zz against the depth h = height - z with
the hydrostatic line rho g h and the Vanel-Clement fit of the report (SPEC.md section 5:
sigma = rho g h above the depth a, rho g (a + l (1 - exp(-(h - a)/l))) below it).
Needs h5py, numpy and matplotlib (Debian: python3-h5py python3-matplotlib).
"""
import json
import sys

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def main(snapshot, report_path, out):
    with h5py.File(snapshot, "r") as f:
        x = f["/particles/position"][()]
        d = f["/particles/diameter"][()]
        j = f["/contacts/j"][()]
        units = f["/particles/position"].attrs.get("units", "d")  # files before 0.1 have none
        units = units.decode() if isinstance(units, bytes) else units
        print(f"{snapshot}: step {f.attrs['step']}, {len(d)} spheres (positions in {units}), "
              f"{np.sum(j >= 0)} particle contacts, {np.sum(j == -1)} side-wall, {np.sum(j == -2)} base")
    report = json.load(open(report_path))
    height = report["height"]
    z = np.asarray(report["stress_zz"]["z"])
    sigma = np.asarray(report["stress_zz"]["sigma"])
    h = height - z
    fits = report["fits"]
    rho_g = fits["rho_g"]
    print(f"pack height {height:.2f} d (top sphere at {x[:, 2].max():.2f}), rho g = {rho_g:.4f}")

    plt.figure(figsize=(6, 4.5))
    plt.plot(h, sigma, "o", ms=3, label=r"$\sigma_{zz}$ (report)")
    hh = np.linspace(0, h.max(), 200)
    plt.plot(hh, rho_g * hh, "k--", lw=1, label=r"hydrostatic $\rho g h$")
    vc = fits.get("vanel_clement")
    if vc:  # null when the report does not trust the fit (its reason is in the report)
        a, l = vc["a"], vc["l"]
        model = np.where(hh < a, rho_g * hh, rho_g * (a + l * (1 - np.exp(-(hh - a) / l))))
        plt.plot(hh, model, "r-", label=f"Vanel-Clement a = {a:.1f} ± {vc['a_error']:.1f} d, "
                                        f"l = {l:.1f} ± {vc['l_error']:.1f} d")
    plt.xlabel("depth h (d)")
    plt.ylabel(r"$\sigma_{zz}$ (m g / d$^2$)")
    plt.legend(fontsize=8)
    plt.tight_layout()
    plt.savefig(out, dpi=120)
    print(f"{out} written")


if __name__ == "__main__":
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    main(*sys.argv[1:])
