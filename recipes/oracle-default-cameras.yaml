# recipes/oracle.yaml with the default recipe's cameras (distance 1.5-3.5 m, elevation 25-65 deg)
# and 6 parts: fitting the ground-truth masks at the paper's camera ranges
# (benchmarks/bench_oracle_fit.py, docs/fit_eval.md).
name: oracle-default-cameras
seed: 3
source:
  kind: procedural
  count: 6
  first_seed: 200
views:
  count: 12
  width: 256
  height: 256
render:
  samples: 2
  adaptive_threshold: 0.0
  max_bounces: 1
masks:
  width_px: 1.5
shards:
  models_per_shard: 3
