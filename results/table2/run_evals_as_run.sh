set -euo pipefail
cd /work/main; . .venv/bin/activate; export OMP_NUM_THREADS=1
ev() { mmots evaluate --quiet --episodes 100 --seed 0 "$@"; }
for s in 1 2; do
  ev --policy "sac:runs/stage1/seed$s" --name "SAC experts" --pipeline-seed "$s" --out "runs/eval/sac_seed$s" &
  ev --policy "dt:runs/models/maidt_seed$s" --name MAIDT --pipeline-seed "$s" --out "runs/eval/maidt_seed$s" &
  wait
done
ev --policy "bc:runs/models/bc_seed1" --name BC --pipeline-seed 1 --out runs/eval/bc_seed1 &
ev --policy "bc:runs/models/bc_seed2" --name BC --pipeline-seed 2 --out runs/eval/bc_seed2 &
wait
echo AVOID-DONE
ev --policy scripted --name scripted --evader flee --episodes 20 --out runs/eval/scripted_flee &
ev --policy "sac:runs/stage1/seed0" --name "SAC experts" --evader flee --episodes 20 --out runs/eval/sac_flee &
wait
ev --policy "dt:runs/models/maidt_seed0" --name MAIDT --evader flee --episodes 20 --out runs/eval/maidt_flee &
ev --policy "bc:runs/models/bc_seed0" --name BC --evader flee --episodes 20 --out runs/eval/bc_flee &
wait
echo ALL-DONE
