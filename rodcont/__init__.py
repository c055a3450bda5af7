"""rodcont: pseudo-arclength continuation of boundary-value problems on CasADi."""

__version__ = "0.1.0"
