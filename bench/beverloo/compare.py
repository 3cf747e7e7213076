#!/usr/bin/env python3
"""Steady discharge rates of a batch of silo discharges against Beverloo's law.

Reads each case's summary.json (the discharge phase's mass_flow_rate and its error, the
measure phase's phi_bulk for the bulk density) and fits
    W^(2/5) = (C rho_b sqrt(g))^(2/5) (D - k d)
by weighted least squares over the outlets that flowed (a clogged outlet has no rate).
Prints a markdown table: W against Beverloo with C = 0.58, k = 1.5 and the fitted C, k.

    python3 bench/beverloo/compare.py BATCH_DIR      (needs numpy)
"""
import json
import math
import pathlib
import sys

import numpy as np


def cases(batch):
    for summary in sorted(pathlib.Path(batch).glob("*/summary.json")):
        s = json.loads(summary.read_text())
        by_type = {p["type"]: p for p in s["phases"]}
        d = by_type["discharge"]
        m = by_type["measure"]
        camp = json.loads((summary.parent / "campaign.json").read_text())
        yield {
            "D": d["outlet_diameter"],
            "W": d["mass_flow_rate"],
            "dW": d["mass_flow_rate_error"],
            "window": d["rate_fit_window"],
            "discharged": d["discharged_mass"],
            "rho_b": m["phi_bulk"] * camp["particles"]["density"],
            "g": camp["gravity"],
            "d": camp["particles"]["diameter"],
        }


def main(batch):
    rows = sorted(cases(batch), key=lambda c: c["D"])
    flowing = [r for r in rows if r["W"] is not None]
    rho_b, g, d = rows[0]["rho_b"], rows[0]["g"], rows[0]["d"]
    D = np.array([r["D"] for r in flowing])
    W = np.array([r["W"] for r in flowing])
    dW = np.array([r["dW"] for r in flowing])
    y = W ** 0.4
    sy = 0.4 * W ** -0.6 * dW
    A = np.vstack([D, np.ones_like(D)]).T
    w = 1.0 / sy ** 2
    cov = np.linalg.inv(A.T @ (A * w[:, None]))
    slope, intercept = cov @ (A.T @ (w * y))
    # The scatter about the line, not the tiny per-rate errors, sets the fit's uncertainty.
    resid = y - (slope * D + intercept)
    dof = max(len(D) - 2, 1)
    scale = max(1.0, float(np.sum(w * resid ** 2)) / dof)
    cov = cov * scale
    k = -intercept / slope
    C = slope ** 2.5 / (rho_b * math.sqrt(g))
    dk = math.sqrt(cov[1, 1] / slope ** 2 + intercept ** 2 * cov[0, 0] / slope ** 4 -
                   2 * intercept * cov[0, 1] / slope ** 3)
    dC = 2.5 * slope ** 1.5 * math.sqrt(cov[0, 0]) / (rho_b * math.sqrt(g))
    print(f"bulk density rho_b = {rho_b:.4f} m/d^3 (phi_bulk of the filled pack)\n")
    print("| D (d) | W (m/tau) | Beverloo C=0.58, k=1.5 | ratio | fit window (tau) | discharged (m) |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        bev = 0.58 * rho_b * math.sqrt(g) * max(r["D"] - 1.5 * d, 0.0) ** 2.5
        if r["W"] is None:
            print(f"| {r['D']:g} | clogged | {bev:.2f} | - | - | {r['discharged']:.0f} |")
        else:
            print(f"| {r['D']:g} | {r['W']:.2f} +- {r['dW']:.2f} | {bev:.2f} | {r['W'] / bev:.3f} | "
                  f"{r['window'][0]:g}-{r['window'][1]:g} | {r['discharged']:.0f} |")
    print(f"\nfit over {len(D)} outlets: C = {C:.3f} +- {dC:.3f}, k = {k:.2f} +- {dk:.2f}")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "runs/beverloo")
