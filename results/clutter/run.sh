#!/usr/bin/env bash
# Pursuit through clutter (issue 18): every command behind results/clutter/, in order.
#   bash results/clutter/run.sh      (from the repository root, in the project's venv)
# Budget cuts forced by the shared 2-core CPU (README): 50 episodes per cell and seed, the 8 m capture
# distance only, a 600-step (300 s) episode limit instead of 3000; the grids of the published table are the
# ones that finished before the deadline (the README lists which seeds each row has).
set -euo pipefail
export OMP_NUM_THREADS=1 HF_HUB_OFFLINE=1
M=results/models
C="--out runs/clutter --episodes 50 --capture-distance 8 --pursuers 2,3,4 --max-steps 600"
run() { python benchmarks/clutter_table.py $C "$@"; }
# 1. the committed models and the scripted pursuer, per pipeline seed (protocol seed 1800 + s)
for s in 0 1 2; do
  run --seeds $s --policy "MAIDT=dt:$M/maidt-seed{s}" --policy "SAC experts=sac:$M/sac-experts-seed{s}" \
    --policy "BC=bc:$M/bc-seed{s}" --policy scripted=scripted --policy "scripted, detours=scripted-detour"
done
# 2. the shield as an extra (mmots.safety): the same policies behind it
for s in 0 1 2; do
  run --seeds $s --policy "scripted, detours+shield=shielded:scripted-detour" \
    --policy "MAIDT+shield=shielded:dt:$M/maidt-seed{s}" --policy "SAC experts+shield=shielded:sac:$M/sac-experts-seed{s}"
done
# 3. the table (every grid found in runs/clutter)
python benchmarks/clutter_table.py $C --seeds 0,1,2 --only-table --table results/clutter/clutter_table \
  --policy MAIDT=x --policy "SAC experts=x" --policy BC=x --policy scripted=x --policy "scripted, detours=x" \
  --policy "scripted, detours+shield=x" --policy "MAIDT+shield=x" --policy "SAC experts+shield=x" \
  --caption "$(cat results/clutter/caption.txt)"
# 4. the pictures
python benchmarks/clutter_layouts.py --policy scripted-detour --name scripted --out results/clutter --pursuers 3
