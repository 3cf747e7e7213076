#!/usr/bin/env bash
# Every side-by-side comparison with LAMMPS built with granpack's flags, in one sitting,
# each with its own alternated rounds and medians: the shared settled pack at 1 and 2
# cores (peer_comparison.sh), the P1 campaign (p1_campaign.sh), the S2 campaign
# (s2_campaign.sh) and the cost against N (n_scaling.sh). Builds the peer first when it
# is missing. Prints the four tables one after the other (docs/BENCHMARKS.md keeps them).
#   bench/compare_all.sh [REPS]        # default 3; about 3 hours on 2 cores at REPS = 3
set -euo pipefail
cd "$(dirname "$0")"
REPS=${1:-3}
./build_lammps.sh >/dev/null
echo "## Settled pack (8000 spheres, 10000 steps)"; ./peer_comparison.sh 10000 "$REPS"; echo
echo "## P1 campaign (2000 spheres)"; ./p1_campaign.sh "$REPS" 2000; echo
echo "## S2 campaign (8000 spheres)"; ./s2_campaign.sh "$REPS" 8000; echo
echo "## Cost against N"; ./n_scaling.sh 2000 "$REPS" 1 8 25
