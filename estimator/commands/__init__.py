"""`fdn` subcommands that belong to the estimator (train, describe, evaluate)."""
