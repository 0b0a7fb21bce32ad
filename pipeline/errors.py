"""The engine's errors; all derive from :class:`schemas.errors.PipelineError`."""

from schemas.errors import (  # noqa: F401 - re-exported for callers of the engine
    ArtifactError,
    BagReadError,
    ConfigError,
    InputDataError,
    InputNotFoundError,
    PipelineError,
    RunNameError,
    SchemaError,
    StageError,
    TopicError,
)


class StageFailedError(StageError):
    """Raised when a stage function raised an unexpected exception; its outputs were discarded."""
