"""One module per ``grasptk`` subcommand: ``HELP``, ``configure(parser)``, ``run(args) -> int``."""
