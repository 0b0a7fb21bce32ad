"""The calibration preset of the twin: a board with ArUco markers and circular holes seen by the rig's camera
and LiDAR from several poses, for a known camera-LiDAR extrinsic (paper 004, sec. 2.2.1).

Scene (vehicle frame: x forward, y left, z up, flat ground at z = 0): the board stands in front of the camera
(which looks left, +y), a wall behind it catches the rays through the holes, the ground below. Both sensors are
the twin's: the pinhole :class:`sim.camera.CameraModel` (each pixel the mean of ``supersample``^2 rays, then the
sensor noise) and :class:`sim.lidar.Lidar` (its beam pattern, range noise and dropout) cast against an
analytic scene of three planes. The rig, and so the true ``T_camera_lidar``, is the preset's, computed as the
recording computes it (``inv(T_vehicle_camera) @ T_vehicle_lidar``).

``write_calibration_folder`` writes the folder that ``orchard calibrate-extrinsic`` reads (layout in
``stages.calibration.folder``) and the truth beside it, in ``truth/extrinsic.yaml``.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml
from pydantic import Field

from schemas.errors import ConfigError
from schemas.ground_truth import SceneClass
from sim.camera import CameraModel
from sim.lidar import Lidar
from sim.params import RigParams, SimModel, SimParams
from sim.rng import stream
from sim.scene import Hits
from sim.trajectory import R_VEHICLE_OPTICAL
from sim.transforms import invert_T, make_T, rot_x, rpy_to_matrix

log = logging.getLogger(__name__)

R_VEHICLE_BOARD = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
"""board axes facing the camera (x right as the camera sees it = vehicle +x, y up = +z, z out of the print = -y)"""


class BoardMarker(SimModel):
    """One printed marker."""

    id: int
    """marker id in the dictionary"""
    centre_m: tuple[float, float]
    """centre (x, y) in the board frame (x right, y up, origin at the board's centre) [m]"""


class CalibBoardParams(SimModel):
    """The board, its poses in front of the rig and the scene behind it.

    The board's fields are those of ``stages.calibration.board.BoardSpec`` (written to ``board.yaml``; a test
    holds the two defaults equal).
    """

    width_m: float = 1.2
    """board width [m]"""
    height_m: float = 1.0
    """board height [m]"""
    marker_dictionary: str = "DICT_4X4_50"
    """cv2.aruco predefined dictionary of the markers"""
    marker_size_m: float = 0.16
    """side of a marker's black square [m]"""
    markers: tuple[BoardMarker, ...] = (BoardMarker(id=0, centre_m=(-0.48, 0.38)),
                                        BoardMarker(id=1, centre_m=(0.48, 0.38)),
                                        BoardMarker(id=2, centre_m=(0.48, -0.38)),
                                        BoardMarker(id=3, centre_m=(-0.48, -0.38)))
    """the printed markers"""
    hole_radius_m: float = 0.12
    """radius of the holes [m]"""
    holes_m: tuple[tuple[float, float], ...] = ((-0.22, 0.20), (0.20, 0.18), (0.26, -0.20), (-0.24, -0.16))
    """hole centres in the board frame [m]"""
    views: int = Field(24, ge=1)
    """board poses: the LiDAR's edge samples place a view's holes within ~2 mm, an error its holes share, so the
    rotation's error falls with the number of views (0.11 deg RMS at 16 views, 0.08 deg at 24 on the demo
    LiDAR over six seeds) [count]"""
    distance_m: tuple[float, float] = (1.2, 2.0)
    """range of the board's distance in front of the camera: from ~2.2 m on the demo LiDAR's 3 deg line spacing
    (11.5 cm there) leaves a 0.24 m wide hole two lines or fewer, often too few edge samples for its circle [m]"""
    lateral_m: float = 0.7
    """board centres spread this far left and right of the optical axis [m]"""
    height_offset_m: float = 0.12
    """board centres spread this far above and below the camera's height [m]"""
    tilt_deg: tuple[float, float, float] = (12.0, 25.0, 20.0)
    """largest pitch, yaw and in-plane roll of the board away from facing the camera [deg]"""
    wall_distance_m: float = 4.5
    """the wall behind the board, this far in front of the camera [m]"""
    supersample: int = Field(3, ge=1)
    """rays per pixel side in the camera image (anti-aliased marker edges) [count]"""
    texture_px_per_m: float = 1200.0
    """resolution of the board's printed texture [px/m]"""


@dataclass(frozen=True)
class BoardPose:
    """A board pose in the vehicle frame."""

    R: np.ndarray
    """``(3, 3)`` board axes in the vehicle frame"""
    t: np.ndarray
    """``(3,)`` board centre in the vehicle frame [m]"""


class BoardScene:
    """Board (with holes), wall and ground as planes; ``cast`` has the signature :class:`sim.lidar.Lidar` uses.

    Every hit reports class GROUND (the LiDAR model's reflectance only); ``surface`` tells them apart.
    """

    def __init__(self, board: CalibBoardParams, pose: BoardPose, wall_y_m: float):
        self.board = board
        self.pose = pose
        self.wall_y_m = wall_y_m

    def surfaces(self, origins: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """First hit of each ray: distance ``t`` (units of the direction; inf on a miss), surface (0 board,
        1 wall, 2 ground, -1 none) and the board coordinates ``(N, 2)`` of the ray's crossing of the board plane."""
        d = np.asarray(directions, float)
        o = np.asarray(origins, float)
        b, P = self.board, self.pose
        n = P.R[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            t_board = ((P.t - o) @ n) / (d @ n)  # origins (N, 3) or one (3,)
            xy = (o @ P.R[:, :2] - P.t @ P.R[:, :2]) + t_board[:, None] * (d @ P.R[:, :2])
            on_board = (np.abs(xy[:, 0]) <= b.width_m / 2) & (np.abs(xy[:, 1]) <= b.height_m / 2) & (t_board > 0)
            for hx, hy in b.holes_m:
                on_board &= (xy[:, 0] - hx) ** 2 + (xy[:, 1] - hy) ** 2 >= b.hole_radius_m ** 2
            t_wall = (self.wall_y_m - o[..., 1]) / d[:, 1]
            t_ground = -o[..., 2] / d[:, 2]
        t = np.full(len(d), np.inf)
        surf = np.full(len(d), -1, np.int8)
        for k, tk in enumerate((t_wall, t_ground, t_board)):
            ok = (tk > 0) & (tk < t) & (on_board if k == 2 else True)
            t = np.where(ok, tk, t)
            surf[ok] = (1, 2, 0)[k]
        return t, surf, xy

    def cast(self, origins: np.ndarray, directions: np.ndarray) -> Hits:
        t, surf, _ = self.surfaces(origins, directions)
        cls = np.where(surf >= 0, SceneClass.GROUND, -1).astype(np.int8)
        return Hits(t=np.minimum(t, 1e30).astype(np.float32), cls=cls, obj=np.zeros(len(t), np.int64))


class _NoLeaves:
    """The orchard :class:`sim.lidar.Lidar` expects, without leaves (it maps leaf hits to their tree)."""

    class leaves:  # mirrors ``Orchard.leaves``
        tree = np.zeros(1, np.int64)


def rig_extrinsic(rig: RigParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``T_vehicle_camera``, ``T_vehicle_lidar`` and the true ``T_camera_lidar`` of ``rig`` (as the twin's
    trajectory builds them)."""
    T_vc = make_T(R_VEHICLE_OPTICAL @ rot_x(np.radians(rig.camera_pitch_deg)), np.asarray(rig.camera_position_m))
    T_vl = make_T(rpy_to_matrix(rig.lidar_rpy_deg), np.asarray(rig.lidar_position_m, float))
    return T_vc, T_vl, invert_T(T_vc) @ T_vl


def board_poses(board: CalibBoardParams, cam: CameraModel, T_vc: np.ndarray, seed: int) -> list[BoardPose]:
    """``board.views`` poses in front of the camera, drawn from the seed, each showing the whole board in the
    image with a 5 % margin."""
    rng = stream(seed, "calibration_board.poses")
    corners = np.array([[sx * board.width_m / 2, sy * board.height_m / 2, 0.0] for sx in (-1, 1) for sy in (-1, 1)])
    poses: list[BoardPose] = []
    for _ in range(1000 * board.views):
        if len(poses) == board.views:
            return poses
        k = len(poses) / max(board.views - 1, 1)  # spread the distances evenly, the rest at random
        dist = board.distance_m[0] + k * (board.distance_m[1] - board.distance_m[0])
        off = rng.uniform(-1, 1, 2) * (board.lateral_m, board.height_offset_m)
        pitch, yaw, roll = np.radians(rng.uniform(-1, 1, 3) * np.asarray(board.tilt_deg))
        R = R_VEHICLE_BOARD @ rpy_to_matrix(np.degrees([pitch, yaw, roll]))
        t = T_vc[:3, 3] + np.array([off[0], dist, off[1]])
        pc = (corners @ R.T + t - T_vc[:3, 3]) @ T_vc[:3, :3]  # corners in the camera frame
        uv = cam.project(pc)
        m = 0.05 * np.array([cam.width, cam.height])
        if np.all(pc[:, 2] > 0.3) and np.all((uv >= m) & (uv <= np.array([cam.width, cam.height]) - m)):
            poses.append(BoardPose(R=R, t=t))
    raise ConfigError(f"calibration board: could not place {board.views} board poses inside the image "
                      f"({cam.width}x{cam.height} px) at {board.distance_m} m")


def board_texture(board: CalibBoardParams) -> np.ndarray:
    """The printed side as a grey image (white board, black markers), row 0 at the board's top [uint8]."""
    import cv2

    ppm = board.texture_px_per_m
    tex = np.full((round(board.height_m * ppm), round(board.width_m * ppm)), 235, np.uint8)
    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, board.marker_dictionary))
    side = round(board.marker_size_m * ppm)
    for m in board.markers:
        img = cv2.aruco.generateImageMarker(dictionary, m.id, side)
        c0 = round((m.centre_m[0] - board.marker_size_m / 2 + board.width_m / 2) * ppm)
        r0 = round((board.height_m / 2 - m.centre_m[1] - board.marker_size_m / 2) * ppm)
        tex[r0:r0 + side, c0:c0 + side] = np.where(img > 127, 235, 25)
    return tex


def render_image(scene: BoardScene, texture: np.ndarray, cam: CameraModel, T_vc: np.ndarray, noise_dn: float,
                 supersample: int, rng: np.random.Generator) -> np.ndarray:
    """The camera's grey image of ``scene`` [uint8]: board texture, a mid-grey wall, a darker ground."""
    import cv2

    b = scene.board
    s = supersample
    # s x s samples per pixel at (i + 0.5) / s - 0.5 (pixel centres on integer coordinates, as the model's)
    uu, vv = np.meshgrid((np.arange(cam.width * s) + 0.5) / s - 0.5, (np.arange(cam.height * s) + 0.5) / s - 0.5)
    rays = np.stack([(uu - cam.cx) / cam.fx, (vv - cam.cy) / cam.fy, np.ones_like(uu)], -1).reshape(-1, 3)
    d = rays @ T_vc[:3, :3].T
    _, surf, xy = scene.surfaces(T_vc[:3, 3], d)
    ppm = b.texture_px_per_m
    col = ((xy[:, 0] + b.width_m / 2) * ppm - 0.5).astype(np.float32)
    row = ((b.height_m / 2 - xy[:, 1]) * ppm - 0.5).astype(np.float32)
    shape = (cam.height * s, cam.width * s)  # remap's maps must stay below 32767 on a side
    board_val = cv2.remap(texture.astype(np.float32), col.reshape(shape), row.reshape(shape), cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_REPLICATE).ravel()
    val = np.choose(surf.astype(np.intp) + 1, [np.float32(160.0), board_val, np.float32(120.0), np.float32(80.0)])
    img = val.reshape(cam.height, s, cam.width, s).mean(axis=(1, 3))
    img = img + rng.normal(0.0, noise_dn, img.shape)
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


def board_document(board: CalibBoardParams) -> dict:
    """``board.yaml``: the board's fields of ``stages.calibration.board.BoardSpec``."""
    keep = ("width_m", "height_m", "marker_dictionary", "marker_size_m", "markers", "hole_radius_m", "holes_m")
    d = board.model_dump(include=set(keep))
    return {k: _plain(d[k]) for k in keep}


def _plain(x):
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    return x


def extrinsic_document(T_cl: np.ndarray) -> dict:
    """The true extrinsic in the layout of ``orchard calibrate-extrinsic``'s output."""
    from scipy.spatial.transform import Rotation

    return {"translation_m": [float(x) for x in T_cl[:3, 3]],
            "rotation_quat_xyzw": [float(x) for x in Rotation.from_matrix(T_cl[:3, :3]).as_quat()],
            "convention": "T_camera_lidar: p_camera = R p_lidar + t; camera optical frame x right, y down, z forward"}


def write_calibration_folder(params: SimParams, out: Path, *, seed: int = 0,
                             board: CalibBoardParams | None = None) -> Path:
    """Render ``board.views`` views of the board with the sensors and rig of ``params`` into ``out``:
    ``view_NN.png`` + ``view_NN.ply``, ``intrinsics.yaml``, ``board.yaml`` and ``truth/extrinsic.yaml``."""
    import cv2
    import open3d as o3d

    board = board or CalibBoardParams()
    out = Path(out)
    if out.exists() and any(out.iterdir()):
        raise ConfigError(f"{out}: already exists and is not empty; choose a new folder")
    (out / "truth").mkdir(parents=True, exist_ok=True)
    cam = CameraModel.from_params(params.camera)
    T_vc, T_vl, T_cl = rig_extrinsic(params.rig)
    texture = board_texture(board)
    wall_y = T_vc[1, 3] + board.wall_distance_m
    for k, pose in enumerate(board_poses(board, cam, T_vc, seed)):
        scene = BoardScene(board, pose, wall_y)
        img = render_image(scene, texture, cam, T_vc, params.camera.noise_dn, board.supersample,
                           stream(seed, "calibration_board.image", k))
        cv2.imwrite(str(out / f"view_{k:02d}.png"), img)
        scan = Lidar(scene, _NoLeaves, params.lidar, seed).scan(T_vl, k)
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(scan.xyz.astype(np.float64)))
        o3d.io.write_point_cloud(str(out / f"view_{k:02d}.ply"), pc, write_ascii=False)
        log.info("view %d: board at %.2f m, %d returns", k, pose.t[1] - T_vc[1, 3], len(scan.xyz))
    (out / "intrinsics.yaml").write_text(yaml.safe_dump(
        {"fx": cam.fx, "fy": cam.fy, "cx": cam.cx, "cy": cam.cy, "width_px": cam.width, "height_px": cam.height,
         "distortion": [0.0] * 5}, sort_keys=False))
    (out / "board.yaml").write_text(yaml.safe_dump(board_document(board), sort_keys=False, default_flow_style=None))
    (out / "truth" / "extrinsic.yaml").write_text(yaml.safe_dump(extrinsic_document(T_cl), sort_keys=False,
                                                                 default_flow_style=None))
    return out
