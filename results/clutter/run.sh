#!/usr/bin/env bash
# Pursuit through clutter (issue 18): every command behind results/clutter/, in order.
#   bash results/clutter/run.sh      (from the repository root, in the project's venv)
# Budget cut forced by the shared 2-core CPU: 50 episodes per cell and seed on the cluttered rows
# (Table 2's own rows keep 100). The stages of the full run are reused from runs/full/stages.
set -euo pipefail
export OMP_NUM_THREADS=1 HF_HUB_OFFLINE=1
# 1. Table 2 with its cluttered rows: every policy of the full profile, the scripted pursuer with detours, and
#    the default MAIDT and experts behind the collision shield
mmots reproduce --profile full --out runs/full --workers 2 --extra-layouts cluttered cluttered_random \
  --layout-episodes 50 --layout-policies dt-team bc-team bc10-team dt sac scripted scripted-detour \
  dt-team-shielded sac-shielded
cp runs/full/table2.md runs/full/table2.csv runs/full/layouts.csv runs/full/run.json results/
# 2. the cluttered rows with their crash shares
python results/clutter/table2_clutter.py --run results --out results/clutter/table2_cluttered.md
# 3. stage 1 on randomised layouts, bare and behind the shield, and the defaults on the same rows (the levers
#    table and its short summary)
for lever in clutter-data clutter-experts clutter-data-shielded clutter-experts-shielded clutter-default-experts \
  clutter-default-maidt; do
  python results/stage2_levers/stage2_levers.py run --lever $lever --seeds 0 1 2 --cache runs/full/stages --out runs/levers
done
python results/stage2_levers/stage2_levers.py table --out runs/levers --results results/stage2_levers --full-cells results/cells.csv
python results/stage2_levers/stage2_levers.py summary --levers clutter-default-experts clutter-experts clutter-experts-shielded \
  clutter-default-maidt clutter-data clutter-data-shielded --out results/clutter/levers_summary.md
# 4. the same models as one profile (every stage cached by step 3 but the scripted pursuer's Table 2 grids)
mmots reproduce --profile clutter --out runs/clutter --cache runs/full/stages --workers 2
mkdir -p results/clutter/profile
cp runs/clutter/table2.md runs/clutter/table2.csv runs/clutter/cells.csv runs/clutter/layouts.csv \
  runs/clutter/run.json results/clutter/profile/
# 5. the pictures
python results/clutter/clutter_layouts.py --policy scripted-detour --name scripted --out results/clutter --pursuers 3
