"""The errors the engine raises, re-exported from :mod:`schemas.errors` (the bottom layer, so stages can raise them)."""

from schemas.errors import (  # noqa: F401 - re-exported for callers of the engine
    ArtifactError,
    BagReadError,
    ConfigError,
    InputDataError,
    InputNotFoundError,
    PipelineError,
    RunLockedError,
    RunNameError,
    SchemaError,
    StageError,
    TopicError,
)


class UsageError(ConfigError):
    """Raised when the command line is malformed: an unknown option or a value out of its range."""


class SchedulerError(PipelineError, ConnectionError):
    """Raised when the Dask scheduler named by --scheduler cannot be reached or started."""
