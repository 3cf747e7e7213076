#!/usr/bin/env python3
"""Compares granpack's and LIGGGHTS' side-wall contacts after the same run from the same
start (bench/liggghts/crosscheck.sh): positions matched by id, and the mobilization
zeta = |F_t| / (mu_w F_n) of the side-wall contacts in the saturated region that
granpack's report defines (below fits.depth_independent_from, above the base region).
usage: compare.py GRANPACK_OUT LIGGGHTS_DUMP MU_WALL [JSON_OUT]"""
import json
import sys

import h5py
import numpy as np

gout, dump, mu_w = sys.argv[1], sys.argv[2], float(sys.argv[3])
json_out = sys.argv[4] if len(sys.argv) > 4 else None

with h5py.File(f"{gout}/snapshots/final.h5") as f:
    gid = f["particles/id"][:]
    gx = f["particles/position"][:]
    R = float(f.attrs["container_radius"])
    ci, cj = f["contacts/i"][:], f["contacts/j"][:]
    fn, ft, pt = f["contacts/force_normal"][:], f["contacts/force_tangential"][:], f["contacts/point"][:]
report = json.load(open(f"{gout}/report/final/report.json"))
regions = report["zeta"]["regions"]
z_lo = regions["base_region_top"]
z_hi = report["height"] - regions["saturated_depth_min"]

rows = np.loadtxt(dump, skiprows=9)
lid, lx, lf = rows[:, 0].astype(np.int64), rows[:, 2:5], rows[:, 5:8]
order = np.argsort(lid)
lid, lx, lf = lid[order], lx[order], lf[order]
assert np.array_equal(lid, np.sort(gid)), "the two runs hold different particles"
gorder = np.argsort(gid)
dx = np.linalg.norm(gx[gorder] - lx, axis=1)

# granpack: its side-wall contacts (j = -1), by the height of the sphere's centre.
side = cj == -1
centre_z = {int(i): z for i, z in zip(gid, gx[:, 2])}
g_z = np.array([centre_z[int(i)] for i in ci[side]])
g_fn = np.linalg.norm(fn[side], axis=1)
g_zeta = np.linalg.norm(ft[side], axis=1) / (mu_w * g_fn)

# LIGGGHTS: a sphere's force from the cylinder is its one contact there; normal: radial.
touch = np.linalg.norm(lf, axis=1) > 0
rho = np.hypot(lx[:, 0], lx[:, 1])
n = np.stack([lx[:, 0] / rho, lx[:, 1] / rho, np.zeros_like(rho)], axis=1)
l_fn_signed = np.sum(lf * n, axis=1)
l_ft = lf - l_fn_signed[:, None] * n
l_zeta_all = np.linalg.norm(l_ft, axis=1) / (mu_w * np.abs(l_fn_signed) + 1e-300)
l_z, l_zeta = lx[touch, 2], l_zeta_all[touch]


def stats(z, zeta):
    sel = (z > z_lo) & (z < z_hi)
    s = zeta[sel]
    return s, {"contacts": int(sel.sum()), "mean_zeta": float(s.mean()), "median_zeta": float(np.median(s)),
               "sd_zeta": float(s.std(ddof=1)), "fraction_near_one": float(np.mean(s >= 0.99)),
               "mean_zeta_error": float(s.std(ddof=1) / np.sqrt(len(s)))}


gs, g = stats(g_z, g_zeta)
ls, l = stats(l_z, l_zeta)
# Two-sample Kolmogorov-Smirnov statistic and its asymptotic p-value.
both = np.sort(np.concatenate([gs, ls]))
D = float(np.max(np.abs(np.searchsorted(np.sort(gs), both, side="right") / len(gs) -
                        np.searchsorted(np.sort(ls), both, side="right") / len(ls))))
ne = len(gs) * len(ls) / (len(gs) + len(ls))
lam = (np.sqrt(ne) + 0.12 + 0.11 / np.sqrt(ne)) * D
p = float(min(1.0, max(0.0, 2 * sum((-1) ** (k - 1) * np.exp(-2 * k * k * lam * lam) for k in range(1, 101)))))
hist_edges = np.linspace(0, 1.02, 52)
result = {
    "region": {"z_min": z_lo, "z_max": z_hi},
    "positions": {"max_difference": float(dx.max()), "median_difference": float(np.median(dx))},
    "side_wall_contacts_total": {"granpack": int(side.sum()), "liggghts": int(touch.sum())},
    "granpack": g, "liggghts": l,
    "ks": {"D": D, "p_value": p},
    "histogram": {"edges": hist_edges.tolist(),
                  "granpack": np.histogram(gs, hist_edges)[0].tolist(),
                  "liggghts": np.histogram(ls, hist_edges)[0].tolist()},
    "granpack_report_side_wall": report["zeta"]["saturated"]["side_wall"].get("fraction_near_one"),
}
print(json.dumps({k: v for k, v in result.items() if k != "histogram"}, indent=2))
if json_out:
    json.dump(result, open(json_out, "w"), indent=2)
