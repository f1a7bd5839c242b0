"""Errors of the world-model package, under one base class."""

from __future__ import annotations


class VtwmError(Exception):
    """Base class of vtwm's errors."""


class WeightsNotFound(VtwmError):
    """Pretrained weights are not at the given path and could not be fetched."""


class InvalidWeights(VtwmError):
    """A weights or checkpoint file that is damaged, of another format, or holds objects that are not
    tensors and plain containers (refused, so that loading a file can never run code)."""
