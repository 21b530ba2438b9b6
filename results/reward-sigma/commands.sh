#!/bin/bash
# The reward-sigma study: D-RLHF's distributional reward model (quick preset: closed-form CRPS, 2000 steps, lr 3e-3,
# no weight decay), diagnosed per item class by `drlhf diagnose`. Writes run folders under $RUNS; then
#   python results/reward-sigma/summarise.py $RUNS --out results/reward-sigma
set -euo pipefail
export OMP_NUM_THREADS=1 MINARI_DATASETS_PATH=${MINARI_DATASETS_PATH:-/tmp/minari-reward-sigma}
RUNS=${RUNS:-/tmp/reward-sigma-runs}
RECIPES=$RUNS/recipes
mkdir -p $RECIPES

# Held-out datasets: the published recipes rebuilt with seed 7 (no committed result uses it).
python - "$RECIPES" <<'PY'
import json, sys
for env, lay, v in [("gridworld", 1, "v1"), ("gridworld", 2, "v1"), ("gridworld", 3, "v1"), ("pointmaze", 2, "v2")]:
    r = json.load(open(f"datasets/recipes/risky/{env}/layout{lay}-{v}.json"))
    r.update(dataset_id=f"heldout/{env}/layout{lay}-seed7-v0", seed=7)
    r["description"] += " Rebuilt with seed 7 (held out: no committed result uses it)."
    json.dump(r, open(f"{sys.argv[1]}/{env}-layout{lay}-seed7.json", "w"), indent=1)
PY
PUBLISHED="risky/gridworld/layout1-v1 risky/gridworld/layout2-v1 risky/gridworld/layout3-v1 risky/pointmaze/layout1-v2 risky/pointmaze/layout2-v2 risky/pointmaze/layout3-v2"
risky-envs datasets build --quiet $PUBLISHED $RECIPES/*.json
# each behaviour policy's noise-free path (its plan), for the item classes
for id in $PUBLISHED; do risky-envs datasets plans $id --out $RUNS/plans-$(echo $id | tr / -).npz; done
for f in $RECIPES/*.json; do risky-envs datasets plans $f --out $RUNS/plans-heldout-$(basename $f .json).npz; done

fit() {  # fit() PART DATASET PLANS NAME [overrides...]
  part=$1 ds=$2 plans=$3 name=$4; shift 4
  drlhf diagnose $ds --method D-RLHF --quiet --plans $plans --seed 0 --out $RUNS/$part/$name --override "$@"
}
QUICK="reward.loss=crps reward.learning_rate=3e-3 reward.weight_decay=0"  # = the quick preset's values

# 1. the convergence curve that chose the budget (held-out layout 2 of each env)
for steps in 250 500 1000 2000; do
  fit curve heldout/gridworld/layout2-seed7-v0 $RUNS/plans-heldout-gridworld-layout2-seed7.npz \
      heldout-gridworld-layout2-seed7-v0-$steps $QUICK reward.steps=$steps
  fit curve heldout/pointmaze/layout2-seed7-v0 $RUNS/plans-heldout-pointmaze-layout2-seed7.npz \
      heldout-pointmaze-layout2-seed7-v0-$steps $QUICK reward.steps=$steps
done
# 2. the chosen budget on the published layouts and the other held-out ones
for id in $PUBLISHED; do
  fit final $id $RUNS/plans-$(echo $id | tr / -).npz $(echo $id | tr / -) $QUICK reward.steps=2000
done
for L in 1 3; do
  fit final heldout/gridworld/layout$L-seed7-v0 $RUNS/plans-heldout-gridworld-layout$L-seed7.npz \
      heldout-gridworld-layout$L-seed7-v0 $QUICK reward.steps=2000
done
# 3. the paper's energy score at the old quick budget, for comparison
for env in gridworld pointmaze; do
  fit energy heldout/$env/layout2-seed7-v0 $RUNS/plans-heldout-$env-layout2-seed7.npz heldout-$env-layout2-seed7-v0 \
      reward.loss=energy reward.steps=300 reward.learning_rate=1e-3 reward.weight_decay=1e-4
done
# ... and at the new budget and learning rate (only the loss differs from the preset)
fit energy heldout/gridworld/layout2-seed7-v0 $RUNS/plans-heldout-gridworld-layout2-seed7.npz \
    heldout-gridworld-layout2-seed7-v0-energy2000 reward.loss=energy reward.steps=2000 reward.learning_rate=3e-3 \
    reward.weight_decay=0
# 4. how reproducible the posterior's own item spreads are (two draw seeds of the diagnostic; no model)
python -c "
from scipy.stats import spearmanr
from drlhf_algos.preferences import from_minari
from drlhf_algos.reward.diagnostics import diagnose
for ds in ['heldout/gridworld/layout2-seed7-v0', 'heldout/pointmaze/layout2-seed7-v0']:
    d = from_minari(ds); a, b = diagnose(d, seed=0), diagnose(d, seed=1)
    print(ds, 'items', a.count.size, 'Spearman(draw seed 0, seed 1) %.3f' % spearmanr(a.posterior_std, b.posterior_std).statistic,
          'Spearman(count, posterior std) %.3f' % spearmanr(a.count, a.posterior_std).statistic)
"
