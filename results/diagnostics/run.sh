#!/usr/bin/env bash
# What the crashed pursuers hit: MAIDT and the SAC experts of the full-profile run (results/models), flown
# again on the same seeded Table 2 episodes (protocol seed = pipeline seed, as in the run) with the
# environment's `collided_with` info recorded, then pooled over the three pipeline seeds. It evaluates afresh
# into runs/diagnostics/ (git-ignored): it needs no committed outcomes.
#   bash results/diagnostics/run.sh      (from the repository root, in the project's venv)
set -euo pipefail
export OMP_NUM_THREADS=1 HF_HUB_OFFLINE=1
out=runs/diagnostics
for s in 0 1 2; do
  mmots evaluate --quiet --policy "dt:results/models/maidt-seed$s" --name dt --seed $s --pipeline-seed $s \
    --episodes 100 --workers 2 --out $out/dt_seed$s
  mmots evaluate --quiet --policy "sac:results/models/sac-experts-seed$s" --name sac --seed $s --pipeline-seed $s \
    --episodes 100 --workers 2 --out $out/sac_seed$s
done
python results/diagnostics/crash_causes.py --evals $out/dt_seed{0,1,2} $out/sac_seed{0,1,2} --out results/diagnostics/crash_causes.md
