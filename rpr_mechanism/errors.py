"""The error type of :mod:`rpr_mechanism`."""

from __future__ import annotations

__all__ = ["DescriptionError"]


class DescriptionError(ValueError):
    """A description that cannot be used: one sentence naming the file and the value."""
