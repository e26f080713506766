"""Closed-loop evaluation (`semnav eval`): metrics, held-out routes, system presets, the runner."""
