"""Exceptions of the dataset layer; all derive from :class:`VtdataError`."""

from __future__ import annotations


class VtdataError(Exception):
    """Base class of dataset and command-line errors (the CLI prints them without a traceback)."""


class DatasetExists(VtdataError):
    """The output folder already holds data and neither resume nor overwrite was asked for."""


class SchemaMismatch(VtdataError):
    """A frame or an existing dataset does not match the expected features; lists every mismatch."""


class NotADataset(VtdataError):
    """A folder that is not a (loadable) LeRobot dataset."""


class MetadataMissing(VtdataError):
    """A LeRobot dataset without vtdata's recording metadata; the message says how to restore it."""


class DiskFull(VtdataError):
    """The device filled up while writing; the message says how much space was left and where."""
