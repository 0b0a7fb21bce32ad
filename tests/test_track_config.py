"""The track config: paper defaults, strictness, documentation, and the tracker registry."""

from __future__ import annotations

import typing

import pytest
from pydantic import BaseModel, ValidationError

from schemas.errors import ConfigError
from schemas.types import Intrinsics
from stages.track.config import TrackConfig, TrackerName
from stages.track.registry import TRACKERS, make_tracker


def test_defaults_are_the_papers_table_a2_values():
    c = TrackConfig()
    assert c.tracker == "points"
    p = c.points
    assert (p.query_interval_frames, p.min_query_score, p.duplicate_radius_px, p.visibility_threshold) == \
        (10, 0.55, 17.0, 0.6)
    assert c.min_track_length == 5
    assert c.motion_prior.min_parallax_deg == 1.2 and c.motion_prior.max_depth_m == 5.0


def test_unknown_keys_and_bad_values_are_errors():
    with pytest.raises(ValidationError, match="extra"):
        TrackConfig.model_validate({"points": {"query_interval": 5}})
    with pytest.raises(ValidationError):
        TrackConfig.model_validate({"tracker": "deepsort"})
    with pytest.raises(ValidationError):
        TrackConfig.model_validate({"points": {"visibility_threshold": 1.5}})


def _models(model: type[BaseModel]):
    yield model
    for f in model.model_fields.values():
        if isinstance(f.annotation, type) and issubclass(f.annotation, BaseModel):
            yield from _models(f.annotation)


def test_every_field_is_documented():
    from tests.conftest import field_docs

    for m in _models(TrackConfig):
        docs = field_docs(m)
        for name, f in m.model_fields.items():
            sub = isinstance(f.annotation, type) and issubclass(f.annotation, BaseModel)
            assert sub or f.description or docs.get(name), f"{m.__name__}.{name} has no docstring"


def test_the_registry_has_exactly_the_configurable_trackers():
    assert set(TRACKERS) == set(typing.get_args(TrackerName))
    K = Intrinsics(500, 500, 320, 240, 640, 480)
    for name in ("points", "hungarian", "sort", "bytetrack"):
        t = make_tracker(TrackConfig(tracker=name), K)
        assert type(t) is TRACKERS[name].cls and t.needs_images == TRACKERS[name].needs_images
        assert len(t.rows()) == 0
    with pytest.raises(ConfigError, match="track.tracker: unknown tracker 'kalman'"):
        TRACKERS.lookup("kalman")
