"""`fdn` subcommands that belong to the environment side (simulate, dataset-stats, demo)."""
