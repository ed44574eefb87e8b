"""Subcommands of the ``hpr`` CLI; see :mod:`hpr.cli`."""
