"""The exception types every stage raises; the command line turns them into one clear line."""

from __future__ import annotations

from pathlib import Path
from typing import Any


class PipelineError(Exception):
    """Base of every error a stage reports to the user instead of a traceback."""

    def __reduce__(self) -> tuple[Any, ...]:
        # Rebuilt from its state, not by calling __init__ again: subclasses take other arguments, and a
        # worker process's error must unpickle in the parent (a pool that cannot unpickle one hangs).
        return _restore, (type(self), self.args, self.__dict__)


def _restore(cls: type[PipelineError], args: tuple[Any, ...], state: dict[str, Any]) -> PipelineError:
    error = cls.__new__(cls)
    error.args = args
    error.__dict__.update(state)
    return error


class ConfigError(PipelineError):
    """A parameter is missing, of the wrong type or out of range."""


class InputFileError(PipelineError):
    """A file a stage reads is unusable; names the file, the field and the reason."""

    def __init__(self, path: str | Path, reason: str, field: str | None = None) -> None:
        self.path = Path(path)
        self.field = field
        self.reason = reason
        where = f"{self.path}" + (f" [{field}]" if field else "")
        super().__init__(f"{where}: {reason}")


class BagError(InputFileError):
    """A bag cannot be read: unknown format, broken index, truncated file."""


class MissingTopicError(BagError):
    """A bag lacks a topic the robot config asks for."""

    def __init__(self, path: str | Path, topic: str, available: list[str]) -> None:
        listed = ", ".join(sorted(available)) or "none"
        super().__init__(path, f"topic {topic!r} not found; topics in the bag: {listed}", field=topic)
        self.topic = topic


class MessageTypeError(BagError):
    """A topic carries a message type other than the one the robot config expects."""


class SchemaError(InputFileError):
    """A stage output (dataset, model, metrics) does not match the schema its reader expects."""


class NoUsableInputError(PipelineError):
    """Every input of a stage was rejected; the individual reasons were reported before."""


class SimulationError(PipelineError):
    """The simulator could not produce what was asked (e.g. no valid world for a seed)."""


class ExecutorError(PipelineError):
    """The executor cannot run the jobs: Ray missing or unreachable, or a job's worker died more times
    than it is retried."""
