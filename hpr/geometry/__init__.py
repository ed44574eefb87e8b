"""Geometry shared by every stage: rotations, (signed) distances, surface quantities."""
