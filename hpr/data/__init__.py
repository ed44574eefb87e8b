"""Sequences: the one data type every stage passes along, and where they come from."""

from hpr.data.sequence import Sequence

__all__ = ["Sequence"]
