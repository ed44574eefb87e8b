"""Geometry shared by every stage: rotations and (signed) distances."""
