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
        if s.get("status") != "completed" or "discharge" not in by_type:
            continue  # still running
        camp = json.loads((summary.parent / "campaign.json").read_text())
        if camp.get("container", {}).get("shape", "cylinder") != "cylinder" or "measure" not in by_type:
            continue  # Beverloo's law is for flat-bottomed silos (a hopper case is reported apart)
        d = by_type["discharge"]
        m = by_type["measure"]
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


def by_outlet(rows):
    """Per outlet: the seeds' rates, their mean and spread (sample standard deviation)."""
    out = {}
    for r in rows:
        out.setdefault(r["D"], []).append(r)
    for D, rs in sorted(out.items()):
        rates = [r["W"] for r in rs if r["W"] is not None]
        mean = float(np.mean(rates)) if rates else None
        spread = float(np.std(rates, ddof=1)) if len(rates) > 1 else (rs[0]["dW"] if rates else None)
        yield D, rs, rates, mean, spread


def main(batch):
    rows = list(cases(batch))
    rho_b = float(np.mean([r["rho_b"] for r in rows]))
    g, d = rows[0]["g"], rows[0]["d"]
    groups = list(by_outlet(rows))
    flowing = [(D, mean, spread) for D, _, rates, mean, spread in groups if rates]
    D = np.array([f[0] for f in flowing])
    W = np.array([f[1] for f in flowing])
    dW = np.array([f[2] for f in flowing])
    y = W ** 0.4
    sy = 0.4 * W ** -0.6 * dW
    A = np.vstack([D, np.ones_like(D)]).T
    w = 1.0 / sy ** 2
    cov = np.linalg.inv(A.T @ (A * w[:, None]))
    slope, intercept = cov @ (A.T @ (w * y))
    # The scatter about the line, when larger than the errors, sets the fit's uncertainty.
    resid = y - (slope * D + intercept)
    dof = max(len(D) - 2, 1)
    cov = cov * max(1.0, float(np.sum(w * resid ** 2)) / dof)
    k = -intercept / slope
    C = slope ** 2.5 / (rho_b * math.sqrt(g))
    dk = math.sqrt(cov[1, 1] / slope ** 2 + intercept ** 2 * cov[0, 0] / slope ** 4 -
                   2 * intercept * cov[0, 1] / slope ** 3)
    dC = 2.5 * slope ** 1.5 * math.sqrt(cov[0, 0]) / (rho_b * math.sqrt(g))
    print(f"bulk density rho_b = {rho_b:.4f} m/d^3 (phi_bulk of the filled packs, mean)\n")
    print("| D (d) | seeds | W (m/tau), mean +- seed spread | per seed | Beverloo C=0.58, k=1.5 | ratio |")
    print("|---|---|---|---|---|---|")
    for Dv, rs, rates, mean, spread in groups:
        bev = 0.58 * rho_b * math.sqrt(g) * max(Dv - 1.5 * d, 0.0) ** 2.5
        seeds = len(rs)
        if not rates:
            print(f"| {Dv:g} | {seeds} | clogged | - | {bev:.2f} | - |")
            continue
        each = ", ".join(f"{x:.2f}" for x in rates)
        clogged = seeds - len(rates)
        note = f" ({clogged} clogged)" if clogged else ""
        print(f"| {Dv:g} | {seeds}{note} | {mean:.2f} +- {spread:.2f} | {each} | {bev:.2f} | {mean / bev:.3f} |")
    print(f"\nfit over {len(D)} outlets: C = {C:.3f} +- {dC:.3f}, k = {k:.2f} +- {dk:.2f}")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "runs/beverloo")
