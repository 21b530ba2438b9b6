#!/usr/bin/env bash
# The phase diagram of the mechanism over data conditions (results/phase-diagram/README.md).
# Each cell: a Gridworld v1 dataset derived from the published recipe of its layout, built, its behaviour policies'
# noise-free paths, and `drlhf phase-cell` (closed-form expectation vs CVaR_0.1 under the posterior). Run from the
# repository root; datasets go to the Minari root (ids phase/gridworld-...-v0), cells to results/phase-diagram/cells/.
set -euo pipefail
export OMP_NUM_THREADS=1
OUT=results/phase-diagram
mkdir -p "$OUT/cells" "$OUT/recipes" "$OUT/plans"
SEED=11  # a seed the published datasets (seed 0) and the committed results do not use
EXACT_CELLS=${EXACT_CELLS:-}  # set after blocks 1-2 (README: the cells chosen for training)

cell() {  # cell NAME LAYOUT EXACT SETTING...
  local name=$1 layout=$2 exact=$3; shift 3
  local id="phase/gridworld-$name-v0"
  [ -f "$OUT/cells/$name.json" ] && return 0
  risky-envs datasets derive "risky/gridworld/layout$layout-v1" --id "$id" --set seed=$SEED "$@" \
    --out "$OUT/recipes/$name.json"
  risky-envs datasets build "$OUT/recipes/$name.json" >/dev/null 2>"$OUT/build.err" || { tail -3 "$OUT/build.err"; exit 1; }
  rm -f "$OUT/build.err"
  risky-envs datasets plans "$OUT/recipes/$name.json" --out "$OUT/plans/$name.npz"
  drlhf phase-cell "$id" --plans "$OUT/plans/$name.npz" $exact --out "$OUT/cells/$name.json" >/dev/null
}

noise() { case $1 in 0.1) echo p01;; 0.2) echo p02;; 0.3) echo p03;; 0.5) echo p05;; esac; }

# 1. layouts x env noise in the risky area
for layout in 1 2 3; do
  for p in 0.1 0.2 0.3 0.5; do
    cell "l$layout-$(noise $p)" "$layout" "" env_kwargs.random_action_prob=$p
  done
done
# 2. one factor at a time around p = 0.3 on layouts 1 and 2 (the published recipe elsewhere): annotator margin,
#    queries, segment length, episodes per policy
for layout in 1 2; do
  base="env_kwargs.random_action_prob=0.3"
  for m in 0.55 0.7 0.8; do cell "l$layout-p03-m${m#0.}" "$layout" "" $base annotators.0.oracle.params.p_risky=$m; done
  for q in 500 8000; do cell "l$layout-p03-q$q" "$layout" "" $base num_queries=$q; done
  for s in 4 12; do cell "l$layout-p03-s$s" "$layout" "" $base segment_length=$s; done
  for e in 30 300; do cell "l$layout-p03-e$e" "$layout" "" $base episodes_per_policy=$e; done
done
# 3. the exact optimum's path side on the cells chosen for training (minutes of dynamic programming each)
for name in $EXACT_CELLS; do
  drlhf phase-cell "phase/gridworld-$name-v0" --plans "$OUT/plans/$name.npz" --exact --out "$OUT/cells/$name.json" >/dev/null
done
python "$OUT/summarise.py"
