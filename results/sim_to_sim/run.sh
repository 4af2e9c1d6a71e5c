#!/usr/bin/env bash
# The sim-to-sim evaluations: the Table 2 grid (protocol seed = pipeline seed, Fig. 6 starts, avoid evader) of
# each policy on one backend: pymunk (the 2-D arena), mujoco (3-D, no wind) or mujoco:wind_speed=3,wind_gust=1.
# Usage: results/sim_to_sim/run.sh BACKEND OUT [EPISODES_PER_CELL (default 100)] [SEEDS (default "0 1 2")];
# one chain per backend, seed by seed; a killed chain resumes cell by cell when run again (a run whose
# cells.json exists is skipped).
set -euo pipefail
backend=$1
out=$2
episodes=${3:-100}
seeds=${4:-0 1 2}
for s in $seeds; do
  for p in default:$s scripted team:results/models/maidt-team-seed$s sac:results/models/sac-experts-seed$s/best; do
    case $p in default:*) name=default ;; team:*) name=dt-team ;; sac:*) name=sac ;; *) name=scripted ;; esac
    dir=$out/$name-seed$s
    [ -f "$dir/cells.json" ] && continue
    mmots evaluate --quiet --policy "$p" --name "$name" --seed $s --pipeline-seed $s --backend "$backend" --episodes $episodes --out "$dir"
  done
done
