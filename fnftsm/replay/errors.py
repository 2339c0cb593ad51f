"""Warnings of the replay feature (the exceptions are fnftsm's own, from :mod:`fnftsm.errors`)."""

from __future__ import annotations

from fnftsm.errors import FnftsmWarning

__all__ = ["ReplayGeometryWarning", "ReplaySizeWarning", "ReplayWarning"]


class ReplayWarning(FnftsmWarning):
    """Base class of the replay warnings."""


class ReplayGeometryWarning(ReplayWarning):
    """Some robot geometry could not be drawn as asked; a fallback (collision meshes, primitives) is used."""


class ReplaySizeWarning(ReplayWarning):
    """A replay is larger than the soft size limit; it was decimated (or kept, when forced)."""
