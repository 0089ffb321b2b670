"""Errors that name what the user wrote wrong (a scenario key, a connection, a parameter)."""
import tomllib
from pathlib import Path


class ConfigError(ValueError):
    """Components that cannot be run together; the message names the scenario key."""


class SimulationError(RuntimeError):
    """A run that cannot go on (a block that raised or returned NaN); the message names the
    component, what it was doing, the time and the connection."""


def read_toml(path: Path, error: type[Exception], what: str) -> dict:
    """The TOML file's tables, or `error` naming the file: missing, or not TOML and where."""
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise error(f"{path}: no such {what}") from None
    except tomllib.TOMLDecodeError as err:
        raise error(f"{path}: not valid TOML: {err}") from None
