#!/usr/bin/env bash
# RiskyAnt gait parameters, risky/ant-v1 and behaviour cloning on it (results/ant-v1/README.md).
set -euo pipefail
export OMP_NUM_THREADS=1
# the gait's parameters: a fit, then two refinements on whole episodes (about 12 + 8 + 7 min here)
python -m risky_envs.policies.ant_gait_fit --out /tmp/ant_gait_fit.npz --seed 1 --generations 40
python -m risky_envs.policies.ant_gait_fit --init /tmp/ant_gait_fit.npz --out /tmp/ant_gait_refined.npz \
    --seed 2 --generations 12 --episodes 2
python -m risky_envs.policies.ant_gait_fit --init /tmp/ant_gait_refined.npz \
    --out risky_envs/policies/ant_gait.npz --seed 5 --generations 10 --episodes 3
# the dataset (about 2 min), its checksums against the pin, its per-policy figures
risky-envs datasets build risky/ant-v1
risky-envs datasets checksum risky/ant-v1
risky-envs datasets info risky/ant-v1
pytest -m slow tests/envs/test_ant_gait.py tests/envs/test_ant_bc.py
# behaviour cloning, 4 seeds x 5 episodes (run here as two processes of two seeds each)
python results/ant-v1/bc.py --dataset risky/ant-v1 --seeds 0 1 --updates 5000 --episodes 5 --out results/ant-v1/bc-seeds01.json
python results/ant-v1/bc.py --dataset risky/ant-v1 --seeds 2 3 --updates 5000 --episodes 5 --out results/ant-v1/bc-seeds23.json
# the CQL Oracle at the quick preset, 4 seeds (then: python -m drlhf_algos.benchmark.pack DIR)
drlhf bench --dataset risky/ant-v1 --methods Oracle --seeds 0 --workers 1 --results results/ant-v1/oracle-quick
drlhf bench --dataset risky/ant-v1 --methods Oracle --seeds 123 321 666 --workers 1 --results results/ant-v1/oracle-quick
