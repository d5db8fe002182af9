"""The ``bcr-hop`` command line: :mod:`bcr_hop_planner.cli.main` and one module per subcommand."""
