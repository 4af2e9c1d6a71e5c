#!/usr/bin/env bash
# The collision shield's results (issue 16): every command behind results/shield/, in order.
#   bash results/shield/run.sh      (from the repository root, in the project's venv; ~1.5 h on the 2-core box)
# The published run flew the Table 2 grids cell by cell (`--capture-distance C --pursuers N`, one process per
# cell, two processes at a time) and seed 0's MAIDT grid whole; the episodes are the same either way.
set -euo pipefail
export OMP_NUM_THREADS=1 HF_HUB_OFFLINE=1
out=runs/shield_table2
# 1. Table 2 protocol (Fig. 6 starts, 5 m jitter, `avoid`, 100 episodes, protocol seed = pipeline seed),
#    MAIDT and the SAC experts of the full run behind the shield
for s in 0 1 2; do
  mmots evaluate --quiet --shield --policy "dt:results/models/maidt-seed$s" --seed $s --pipeline-seed $s \
    --episodes 100 --workers 2 --out $out/dt_seed$s
  mmots evaluate --quiet --shield --policy "sac:results/models/sac-experts-seed$s" --seed $s --pipeline-seed $s \
    --episodes 100 --workers 2 --out $out/sac_seed$s
done
# the unshielded grids of the same episodes (the full run's outcomes are not committed: results/README.md)
for s in 0 1 2; do
  mmots evaluate --quiet --policy "dt:results/models/maidt-seed$s" --name dt --seed $s --pipeline-seed $s \
    --episodes 100 --workers 2 --out runs/table2_unshielded/dt_seed$s
  mmots evaluate --quiet --policy "sac:results/models/sac-experts-seed$s" --name sac --seed $s --pipeline-seed $s \
    --episodes 100 --workers 2 --out runs/table2_unshielded/sac_seed$s
done
python results/shield/shield_tables.py --out results/shield/table2_shielded \
  --unshielded runs/table2_unshielded/*_seed? --shielded $out/*_seed? \
  --causes results/diagnostics/crash_causes.md \
  --title "Table 2 protocol: shielded beside unshielded (3 pipeline seeds, 100 episodes per cell and seed)" \
  --caption "..."   # the caption of table2_shielded.md

# 2. Where nothing was tuned: random starts, the random layout of seed 1000, the `flee` evader, protocol seed
#    1000 + pipeline seed; each seed's models; 8 m only and a 600-step limit (the CPU budget)
U=runs/shield_untuned50
for s in 0 1 2; do
  D=results/models/maidt-seed$s S=results/models/sac-experts-seed$s
  python results/shield/shield_untuned.py --out $U/seed$s --seed $((1000 + s)) --layout-seed 1000 --pipeline-seed $s \
    --episodes 50 --max-steps 600 --capture-distance 8 --pursuers 2,3,4 \
    --policy dt=dt:$D --policy dt+shield=shielded:dt:$D --policy sac=sac:$S --policy sac+shield=shielded:sac:$S
done
python results/shield/shield_tables.py --out results/shield/untuned \
  --unshielded $U/seed{0,1,2}/dt $U/seed{0,1,2}/sac --shielded $U/seed{0,1,2}/dt+shield $U/seed{0,1,2}/sac+shield \
  --title "Where nothing was tuned: ..." --caption "..."   # the title and caption of untuned.md

# 3. What it costs and why it is built the way it is (development protocol seed 500, never used for a table)
DT=results/models/maidt-seed0
for mode in search backup; do
  python results/shield/shield_perf.py --policy dt:$DT --episodes 100 --seed 500 --mode $mode \
    --out results/shield/perf_dt_$mode.json
done
python results/shield/shield_blind_spots.py --policy dt:$DT --episodes 50 --seed 500 > results/shield/blind_spots.json
