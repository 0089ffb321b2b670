"""Errors that name what the user wrote wrong (a scenario key, a connection, a parameter)."""


class ConfigError(ValueError):
    """Components that cannot be run together; the message names the scenario key."""
