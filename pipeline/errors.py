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
