#!/usr/bin/env bash
# The evaluations behind results/table2 (run from the repository root after the models exist; see README.md).
set -euo pipefail
export OMP_NUM_THREADS=1
E=${EPISODES:-100}
F=${FLEE_EPISODES:-20}  # the flee rows: fewer episodes (a flee episode the pursuers lose runs all 3000 steps)
ev() { mmots evaluate --quiet --episodes "$E" --seed 0 "$@"; }
ev --policy scripted --name scripted --out runs/eval/scripted &
ev --policy scripted --name scripted --evader flee --episodes "$F" --out runs/eval/scripted_flee &
wait
for s in 0 1 2; do
  ev --policy "sac:runs/stage1/seed$s" --name "SAC experts" --pipeline-seed "$s" --out "runs/eval/sac_seed$s" &
  ev --policy "dt:runs/models/maidt_seed$s" --name MAIDT --pipeline-seed "$s" --out "runs/eval/maidt_seed$s" &
  wait
  ev --policy "bc:runs/models/bc_seed$s" --name BC --pipeline-seed "$s" --out "runs/eval/bc_seed$s" &
  wait
done
ev --policy "dt:runs/models/maidt_seed0" --name MAIDT --evader flee --episodes "$F" --out runs/eval/maidt_flee &
ev --policy "sac:runs/stage1/seed0" --name "SAC experts" --evader flee --episodes "$F" --out runs/eval/sac_flee &
wait
ev --policy "bc:runs/models/bc_seed0" --name BC --evader flee --episodes "$F" --out runs/eval/bc_flee
