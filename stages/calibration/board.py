"""The calibration board's geometry: its outline, ArUco markers and circular holes, in the board frame.

Board frame: origin at the board's centre, x to the right and y up as one faces the printed side, z out of the
printed side (towards the sensors). The file ``board.yaml`` in a calibration folder holds these fields.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from schemas.errors import ConfigError, InputNotFoundError


class Marker(BaseModel):
    """One square ArUco marker printed on the board, its sides parallel to the board's edges."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    id: int = Field(ge=0)
    """marker id in the dictionary"""
    centre_m: tuple[float, float]
    """marker centre (x, y) in the board frame [m]"""


class BoardSpec(BaseModel):
    """A flat board with square ArUco markers and circular holes of one radius.

    The default is the board of the twin (``sim.calibration_board``): 1.2 m x 1.0 m, four 0.16 m markers of
    DICT_4X4_50 in its corners, four holes of 0.12 m radius on an irregular quadrilateral: its six centre distances
    (0.36-0.63 m) differ pairwise by at least 2.5 cm, so every three of the holes form a scalene triangle unlike
    the others, and any three found holes identify themselves.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    width_m: float = Field(1.2, gt=0)
    """board width along x [m]"""
    height_m: float = Field(1.0, gt=0)
    """board height along y [m]"""
    marker_dictionary: str = "DICT_4X4_50"
    """name of the predefined ArUco dictionary (``cv2.aruco.DICT_*``)"""
    marker_size_m: float = Field(0.16, gt=0)
    """side of a marker's black square [m]"""
    markers: tuple[Marker, ...] = (Marker(id=0, centre_m=(-0.48, 0.38)), Marker(id=1, centre_m=(0.48, 0.38)),
                                   Marker(id=2, centre_m=(0.48, -0.38)), Marker(id=3, centre_m=(-0.48, -0.38)))
    """the printed markers"""
    hole_radius_m: float = Field(0.12, gt=0)
    """radius of every hole [m]"""
    holes_m: tuple[tuple[float, float], ...] = ((-0.22, 0.20), (0.20, 0.18), (0.26, -0.20), (-0.24, -0.16))
    """hole centres (x, y) in the board frame [m]"""

    def marker_corners(self, marker: Marker) -> np.ndarray:
        """The marker's corners ``(4, 3)`` in the board frame, in ArUco's order (top-left, top-right,
        bottom-right, bottom-left as seen upright) [m]."""
        h = self.marker_size_m / 2
        cx, cy = marker.centre_m
        return np.array([[cx - h, cy + h, 0.0], [cx + h, cy + h, 0.0], [cx + h, cy - h, 0.0], [cx - h, cy - h, 0.0]])

    def holes_3d(self) -> np.ndarray:
        """Hole centres ``(H, 3)`` in the board frame (z = 0) [m]."""
        h = np.asarray(self.holes_m, float).reshape(-1, 2)
        return np.column_stack([h, np.zeros(len(h))])

    def aruco_dictionary(self):
        """The ``cv2.aruco`` dictionary named by :attr:`marker_dictionary`."""
        import cv2

        code = getattr(cv2.aruco, self.marker_dictionary, None)
        if not isinstance(code, int) or not self.marker_dictionary.startswith("DICT_"):
            raise ConfigError(f"board: marker_dictionary {self.marker_dictionary!r} is not a cv2.aruco dictionary "
                              f"(e.g. DICT_4X4_50, DICT_5X5_100, DICT_ARUCO_ORIGINAL)")
        return cv2.aruco.getPredefinedDictionary(code)


def load_board(path: Path | None, **overrides) -> BoardSpec:
    """The board described in the YAML file ``path`` (fields of :class:`BoardSpec`) with the ``overrides`` that
    are not None applied; ``path`` None gives the default board with the overrides."""
    data: dict = {}
    if path is not None:
        if not Path(path).is_file():
            raise InputNotFoundError(f"{path}: no board description (a YAML file of BoardSpec fields)")
        try:
            data = yaml.safe_load(Path(path).read_text()) or {}
        except (OSError, yaml.YAMLError) as exc:
            raise ConfigError(f"{path}: cannot read the board description: {exc}") from None
        if not isinstance(data, dict):
            raise ConfigError(f"{path}: a board description is a mapping, got {type(data).__name__}")
    data.update({k: v for k, v in overrides.items() if v is not None})
    try:
        return BoardSpec(**data)
    except ValidationError as exc:
        err = exc.errors()[0]
        where = ".".join(str(x) for x in err["loc"])
        raise ConfigError(f"{path}: board field {where}: {err['msg']} (value {err.get('input')!r})") from None
