"""Trajectory selection, Sec. III-B: elevation map, collision filter, cost map, scoring, switching.

Pure functions and dataclasses over all K candidates at once; the runtime tasks call them.
Modules: `elevation`, `collision`, `costmap`, `scoring`, `switching`, `arcs`.
"""
