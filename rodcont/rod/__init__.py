"""Kirchhoff-rod references: linear stability, localized helix, writhe/twist geometry, uniform ply.

The submodules are pure numpy/scipy and are imported explicitly, e.g.
``from rodcont.rod.stability import critical_moment``.
"""
