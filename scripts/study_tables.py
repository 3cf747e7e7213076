#!/usr/bin/env python3
"""Markdown tables of a batch summary (DIR/summary.json of `granpack batch`), as
docs/VALIDATION.md shows them: each quantity as its seed mean +- standard deviation.

    scripts/study_tables.py runs/study-reduced/summary.json [QUANTITY ...]
"""
import json
import sys

DEFAULT = ["phi_core", "phi_section", "coordination_core", "height_over_R", "vanel_clement_a",
           "vanel_clement_l", "vanel_clement_kappa", "modified_janssen_l", "saturation_depth_over_R",
           "wall_decay_length", "wall_seconds"]


def cell(stat, digits):
    if stat["mean"] is None:
        return "-"
    text = f"{stat['mean']:.{digits}f}"
    if stat["std"] is not None:
        text += f" ± {stat['std']:.{digits}f}"
    if stat["n"] is not None and stat.get("n", 0) and stat["n"] < 3:
        text += f" (n={stat['n']})"
    return text


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    summary = json.load(open(sys.argv[1]))
    quantities = sys.argv[2:] or DEFAULT
    digits = {"phi_core": 4, "phi_section": 4, "coordination_core": 2, "wall_seconds": 0}
    print("| case | seeds | " + " | ".join(quantities) + " |")
    print("|---|---|" + "---|" * len(quantities))
    for g in summary["groups"]:
        row = [g["group"], str(g["seeds"])] + [cell(g[q], digits.get(q, 2)) for q in quantities]
        print("| " + " | ".join(row) + " |")


if __name__ == "__main__":
    main()
