#!/bin/bash
# usage: planar_bitcheck.sh BINARY OUT: the planar outputs (simulate CSVs, small benchmarks) of one binary,
# to compare between revisions (docs/decisions.md, "The robot seam"): run it with the old and the new
# binary from the repository root, then compare the CSVs byte for byte and the benchmark JSONs without
# their timings.
B=$1; O=$2; mkdir -p $O
cd "$(git rev-parse --show-toplevel)"
for p in none gpm gpm-steepest sweep clairvoyant model:models/beyond/discrete-success-random-init shield:gpm-steepest; do
  n=$(echo $p | tr ':/' '__'); $B simulate --policy $p --out $O/sim-$n > $O/sim-$n.log 2>&1
done
for p in cbf priority mpc relaxed-clairvoyant model:models/relaxed/filter-mix; do
  n=$(echo $p | tr ':/' '__'); $B simulate --policy $p --tube-mm 10 --out $O/simt-$n > $O/simt-$n.log 2>&1
done
$B benchmark --family dev --sets 1 --episodes 30 --threads 1 --latency-episodes 1 --distribution free \
  --policies none,gpm,gpm-steepest,sweep,cbf,priority,model:models/beyond/discrete-success-random-init,shield:gpm-steepest \
  --out $O/bench-free > $O/bench-free.log 2>&1
$B benchmark --family dev --sets 1 --episodes 20 --threads 1 --latency-episodes 1 --distribution moving --obstacles 2 \
  --tube-mm 0,10 --policies clairvoyant,mpc,relaxed-clairvoyant,cbf,model:models/relaxed/filter-mix \
  --out $O/bench-moving > $O/bench-moving.log 2>&1
echo done > $O/DONE
