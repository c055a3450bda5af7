"""Kirchhoff-rod references: linear stability, localized helix, writhe/twist geometry, uniform ply.

The reference submodules (stability, localized, writhe, ply, symmetry) are pure numpy/scipy;
the scene modules (model, boundary, scenes, monitors, plots) build the CasADi problems and
their pictures. All are imported explicitly, e.g.
``from rodcont.rod.stability import critical_moment``.
"""
