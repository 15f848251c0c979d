#!/usr/bin/env bash
# The example report of the README: SeeX vs Plan2Explore on toy_reach (debug preset, 2 seeds),
# every analysis, then `seex report`. About 10 minutes on 2 CPU cores.
#   bash examples/report_toy.sh [RUNS_DIR] [REPORT_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
export OMP_NUM_THREADS=1
R=${1:-runs/example}
C="task=toy_reach distractors=driving preset=debug logger.progress=false logger.tensorboard=false"
for a in seex plan2explore; do for s in 0 1; do
  nice .venv/bin/seex pretrain agent=$a $C frames=1500 snapshots=[] train.media_every=500 seed=$s run_dir=$R/pretrain/$a/s$s
  nice .venv/bin/seex finetune snapshot=$R/pretrain/$a/s$s/snapshots/snapshot_1500.pt task=toy_reach frames=900 train.eval_every=300 run_dir=$R/pretrain/$a/s$s/finetune/toy_reach-s$s logger.progress=false logger.tensorboard=false
done; done
mkdir -p $R/analysis
nice .venv/bin/seex analyze uncertainty snapshots=[$R/pretrain/seex/s0/snapshots/snapshot_1500.pt,$R/pretrain/plan2explore/s0/snapshots/snapshot_1500.pt] states=300 fit_states=300 fit_updates=300 out=$R/analysis/uncertainty_random.json > /dev/null
nice .venv/bin/seex analyze uncertainty snapshots=[$R/pretrain/seex/s0/snapshots/snapshot_1500.pt,$R/pretrain/plan2explore/s0/snapshots/snapshot_1500.pt] policy=$R/pretrain/seex/s0/snapshots/snapshot_1500.pt states=300 fit_states=300 fit_updates=300 out=$R/analysis/uncertainty_seex.json > /dev/null
for a in seex plan2explore; do for s in 0 1; do
  nice .venv/bin/seex analyze ood snapshot=$R/pretrain/$a/s$s/finetune/toy_reach-s$s/snapshots/snapshot_900.pt episodes=5 out=$R/analysis/ood_${a}_s$s.json > /dev/null
done
  nice .venv/bin/seex analyze coverage run_dir=$R/pretrain/$a/s0 out=$R/analysis/coverage_$a.json > /dev/null
done
nice .venv/bin/seex analyze separation snapshot=$R/pretrain/seex/s0/snapshots/snapshot_1500.pt episodes=2 out=$R/analysis/separation_seex.json > /dev/null
nice .venv/bin/seex report runs="$R/**/result.json" out=${2:-report/example}
echo "open ${2:-report/example}/index.html"
