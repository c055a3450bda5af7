"""The built-in elastica as a scene kind: the ``wall`` section (:mod:`rodcont.registry`)."""

from __future__ import annotations

from ..registry import SceneKind, register
from . import elastica_wall

SECTIONS = {"wall": {"height": ((int, float, type(None)), None)}}

register(SceneKind("elastica", {"elastica": elastica_wall.scene}, SECTIONS))
