"""``orchard calibrate-extrinsic FOLDER --out extrinsic.yaml``: the camera-LiDAR extrinsic from a board with
ArUco markers and circular holes; ``orchard sim-calib-board FOLDER``: the twin's views of such a board."""

from __future__ import annotations

import argparse
from pathlib import Path

from pipeline.argtypes import finite_float, positive_int

EPILOG = """examples:
  orchard sim-calib-board /tmp/calib --preset demo        (the twin's board, 24 views, true extrinsic in truth/)
  orchard calibrate-extrinsic /tmp/calib --out extrinsic.yaml
  orchard calibrate-extrinsic FOLDER --out extrinsic.yaml --marker-dict DICT_5X5_100 --hole-radius 0.15
  orchard calibrate-extrinsic FOLDER --out extrinsic.yaml --board my_board.yaml --skip-bad-views

FOLDER holds intrinsics.yaml (fx, fy, cx, cy [px], optional distortion), optionally board.yaml (the
board's geometry; default: the twin's board), and one image (.png/.jpg) + one scan (.ply/.pcd/.npy, LiDAR
frame) per board pose with the same name. The output is T_camera_lidar, p_camera = R p_lidar + t
(camera optical frame x right, y down, z forward): translation_m [x, y, z] and rotation_quat_xyzw
[x, y, z, w], with the residual of every view.
"""


def register(subparsers) -> None:
    p = subparsers.add_parser("calibrate-extrinsic", help="camera-LiDAR extrinsic from a marker board with holes",
                              description="Estimate T_camera_lidar from views of a calibration board with ArUco "
                                          "markers (camera pose by PnP) and circular holes (centres in the scan by "
                                          "RANSAC circle fitting), joined by one Kabsch fit (paper 004, 2.2.1).",
                              epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("folder", type=Path, metavar="FOLDER", help="calibration folder (images, scans, intrinsics)")
    p.add_argument("--out", type=Path, required=True, metavar="YAML", help="output file, e.g. extrinsic.yaml")
    p.add_argument("--board", type=Path, metavar="YAML", help="board geometry (default: FOLDER/board.yaml if "
                   "present, else the twin's board)")
    p.add_argument("--intrinsics", type=Path, metavar="YAML", help="camera intrinsics (default FOLDER/intrinsics.yaml)")
    p.add_argument("--marker-dict", metavar="NAME", help="ArUco dictionary, e.g. DICT_4X4_50 (overrides the board)")
    p.add_argument("--marker-size", type=finite_float(low=0.0), metavar="M",
                   help="marker side [m] (overrides the board)")
    p.add_argument("--hole-radius", type=finite_float(low=0.0), metavar="M",
                   help="hole radius [m] (overrides the board)")
    p.add_argument("--skip-bad-views", action="store_true",
                   help="leave out views whose markers or holes are not found (default: stop with an error)")
    p.set_defaults(func=cmd_calibrate_extrinsic)

    p = subparsers.add_parser("sim-calib-board", help="render the twin's calibration board views (known extrinsic)",
                              description="Render views of a calibration board with the twin's camera and LiDAR "
                                          "(rig and sensors of a preset) into FOLDER, the true extrinsic in "
                                          "FOLDER/truth/extrinsic.yaml.",
                              epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("folder", type=Path, metavar="FOLDER", help="output folder (new or empty)")
    p.add_argument("--preset", default="demo", help="twin preset whose rig and sensors render the board "
                   "(default demo)")
    p.add_argument("--views", type=positive_int, default=24, metavar="N", help="board poses (default 24)")
    p.add_argument("--seed", type=int, default=0, help="random seed of the poses and the noise (default 0)")
    p.set_defaults(func=cmd_sim_calib_board)


def cmd_calibrate_extrinsic(args) -> int:
    from stages.calibration import CalibrationConfig
    from stages.calibration.board import load_board
    from stages.calibration.extrinsic import calibrate, write_extrinsic
    from stages.calibration.folder import list_views, read_intrinsics

    board_file = args.board or (args.folder / "board.yaml" if (args.folder / "board.yaml").is_file() else None)
    board = load_board(board_file, marker_dictionary=args.marker_dict, marker_size_m=args.marker_size,
                       hole_radius_m=args.hole_radius)
    views = list_views(args.folder)
    intr = read_intrinsics(args.intrinsics or args.folder / "intrinsics.yaml")
    ext = calibrate(views, board, intr, CalibrationConfig(), skip_bad_views=args.skip_bad_views)
    out = write_extrinsic(args.out, ext, board)
    rms = float((ext.residuals_m ** 2).mean() ** 0.5)
    print(f"extrinsic: {out} (T_camera_lidar from {len(ext.residuals_m)} hole pairs in {len(ext.views)} of "
          f"{len(views)} views; residual RMS {1e3 * rms:.1f} mm, max {1e3 * ext.residuals_m.max():.1f} mm)")
    print(f"  translation_m: [{', '.join(f'{x:.4f}' for x in ext.t)}]")
    return 0


def cmd_sim_calib_board(args) -> int:
    from sim.calibration_board import CalibBoardParams, write_calibration_folder
    from sim.presets import preset

    out = write_calibration_folder(preset(args.preset), args.folder, seed=args.seed,
                                   board=CalibBoardParams(views=args.views))
    print(f"calibration folder: {out} ({args.views} views; true extrinsic in {out / 'truth' / 'extrinsic.yaml'})")
    return 0
