"""The project's error hierarchy: one base, one subclass per kind of failure.

Every subclass also inherits the builtin that fits, so callers that only know
Python's exceptions still catch them (``except OSError`` catches a bag that
cannot be read). Messages name the file, topic, field, value and unit involved.
"""

from __future__ import annotations


class PipelineError(Exception):
    """Raised for every known failure of the pipeline; the CLI prints it as one line."""


class ConfigError(PipelineError, ValueError):
    """Raised when a run config is missing, malformed or has an invalid value."""


class RunNameError(ConfigError):
    """Raised when a run name is not of the form ``[A-Za-z0-9_-]+``."""


class SchemaError(PipelineError, ValueError):
    """Raised when a table does not match the schema of its artifact."""


class InputNotFoundError(PipelineError, FileNotFoundError):
    """Raised when a raw input (bag, folder, CSV) or an upstream artifact is missing."""


class BagReadError(PipelineError, OSError):
    """Raised when a ROS bag cannot be opened or is truncated or corrupt."""


class TopicError(PipelineError, KeyError):
    """Raised when a topic named in the run config is absent from the bag or has the wrong type."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class InputDataError(PipelineError, ValueError):
    """Raised when input records are unusable (no valid GNSS fix, all poses NaN, bad CSV column)."""


class StageError(PipelineError, RuntimeError):
    """Raised when a stage cannot produce its outputs from valid inputs."""


class ArtifactError(PipelineError, OSError):
    """Raised when an artifact or manifest on disk is unreadable or inconsistent."""


class UnknownChoiceError(ConfigError):
    """Raised when a config value names no registered implementation (detector, tracker, solver)."""


class ReportSchemaError(SchemaError):
    """Raised when a JSON report does not match its model (on write or on read); names file, field and value."""


class RunLockedError(PipelineError, BlockingIOError):
    """Raised when another process is running or cleaning the same run (it holds the run's lock)."""
