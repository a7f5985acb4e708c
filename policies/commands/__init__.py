"""``fdn`` subcommands implemented in ``policies``."""
