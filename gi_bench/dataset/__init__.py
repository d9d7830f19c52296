"""On-disk dataset layout, manifest, atomic writes and executors."""
