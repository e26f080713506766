"""Simulated 2.5-D outdoor world, mock sensors and robot."""
