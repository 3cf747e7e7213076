"""One row of a campaign comparison table (bench/p1_campaign.sh, bench/s2_campaign.sh).

    campaign_table.py NAME "T1 T2 ..." "phi_core phi_section height;..."

prints the median wall time, every run's time, and the mean +- sd of the pack
statistics over the runs.
"""
import statistics
import sys

name, times, stats = sys.argv[1], [float(x) for x in sys.argv[2].split()], sys.argv[3]
rows = [[float(v) for v in r.split()] for r in stats.split(";") if r.strip()]


def mean_sd(i):
    v = [r[i] for r in rows]
    return f"{statistics.mean(v):.4f} +- {statistics.stdev(v):.4f}" if len(v) > 1 else f"{v[0]:.4f}"


print(f"| {name} | {statistics.median(times):.1f} | {', '.join(f'{t:.1f}' for t in times)} "
      f"| {mean_sd(0)} | {mean_sd(1)} | {mean_sd(2)} |")
