"""Split builder: recipes to shards, executors, manifest, verify, status, export."""
