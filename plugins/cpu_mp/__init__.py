"""The `cpu_mp` backend: the reference's kernels on shards of the particles in worker processes."""
