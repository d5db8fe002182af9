"""Subcommands of the ``bcr-hop`` command line (see :mod:`bcr_hop_planner.cli`)."""
