# The paper's training split: ABC chunks 1-50 (abc_0001 .. abc_0050), 50 views at 512x512.
# Point source.path at the folder holding the unpacked ABC chunks (STEP + features + OBJ).
name: wireframe100k-train
seed: 2026
source:
  kind: abc
  path: /data/abc
  chunks: [abc_0001, abc_0002, abc_0003, abc_0004, abc_0005, abc_0006, abc_0007, abc_0008, abc_0009, abc_0010,
           abc_0011, abc_0012, abc_0013, abc_0014, abc_0015, abc_0016, abc_0017, abc_0018, abc_0019, abc_0020,
           abc_0021, abc_0022, abc_0023, abc_0024, abc_0025, abc_0026, abc_0027, abc_0028, abc_0029, abc_0030,
           abc_0031, abc_0032, abc_0033, abc_0034, abc_0035, abc_0036, abc_0037, abc_0038, abc_0039, abc_0040,
           abc_0041, abc_0042, abc_0043, abc_0044, abc_0045, abc_0046, abc_0047, abc_0048, abc_0049, abc_0050]
views:
  count: 50
  width: 512
  height: 512
render:
  samples: 16
  denoise: true
assets:
  # The eight HDRIs that ship with bpy (no download). For the larger Poly Haven / ambientCG
  # libraries: tools/fetch_assets.py --pin LIST.json, then library: LIST.json and cache_dir (or
  # $WIREFRAME100K_ASSET_CACHE) pointing at the cache (docs/render.md, Assets).
  library: embedded
  split: train
shards:
  models_per_shard: 20
