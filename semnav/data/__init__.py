"""Synthetic training data: labels, sample format, shards, voxelisation."""
