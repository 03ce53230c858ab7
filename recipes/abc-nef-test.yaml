# ABC-NEF benchmark setting: test objects of ABC chunk 0, 50 views each.
# The model ids come from an id list file you provide (one ABC id a line, e.g. 00000050).
name: abc-nef-test
seed: 2027
source:
  kind: abc
  path: /data/abc
  chunks: [abc_0000]
  ids_file: abc_nef_test_ids.txt
views:
  count: 50
  width: 512
  height: 512
render:
  samples: 16
  denoise: true
assets:
  split: test
shards:
  models_per_shard: 10
