#!/usr/bin/env bash
# The sim-to-sim evaluations: the Table 2 grid (protocol seed = pipeline seed, 100 episodes per cell, Fig. 6
# starts, avoid evader) of each policy on the 3-D backend, without wind (mujoco) and with wind
# (mujoco:wind_speed=3,wind_gust=1). Usage: results/sim_to_sim/run.sh BACKEND OUT  (one chain per backend;
# a killed chain resumes cell by cell when run again). The 2-D cells beside them are results/cells.csv.
set -euo pipefail
backend=$1
out=$2
for s in 0 1 2; do
  for p in scripted team:results/models/maidt-team-seed$s sac:results/models/sac-experts-seed$s/best; do
    case $p in team:*) name=dt-team ;; sac:*) name=sac ;; *) name=scripted ;; esac
    dir=$out/$name-seed$s
    [ -f "$dir/cells.json" ] && continue
    mmots evaluate --quiet --policy "$p" --name "$name" --seed $s --pipeline-seed $s --backend "$backend" --out "$dir"
  done
done
