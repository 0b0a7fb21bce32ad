"""``orchard sim PRESET --out DIR``: generate a synthetic recording (ROS bag + truth) and optionally a preview."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import get_args

from pipeline.argtypes import finite_float, non_negative_int, positive_int

EPILOG = """examples:
  orchard sim tiny --out /tmp/sim-tiny --preview
  orchard sim demo --out /tmp/sim-demo --seed 3 --format mcap
  orchard sim demo --out /tmp/sim-hd --width 1280 --height 720 --fps 30 --duration 60
  orchard sim paper --out /data/sim-paper --duration 120      (a partial paper-scale run)
  orchard sim paper-lite --out /data/sim-lite                 (the paper's block at 512x320, 12 fps)
  orchard sim tiny --out /tmp/sim-later --seed 0 --recording-seed 7 --days-after 21 --far-end --reverse-rows
                                                              (the same orchard three weeks later, driven backwards)
"""


def register(subparsers) -> None:
    # the preset names as the simulate stage's config declares them (a test holds them equal to
    # sim.presets.PRESETS): building the parser must not import the twin, which costs ~0.4 s per command
    from stages.simulate.config import SimConfig

    presets = get_args(SimConfig.model_fields["preset"].annotation)
    p = subparsers.add_parser("sim", help="generate a synthetic orchard recording: ROS bag + ground truth",
                              description="Generate the synthetic orchard twin: a ROS bag (camera, CameraInfo, GNSS, "
                                          "fused and raw VIO poses, IMU, LiDAR) and its ground-truth folder.",
                              epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("preset", choices=sorted(presets), metavar="PRESET", help=f"one of {', '.join(presets)}")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder (bag + truth/)")
    p.add_argument("--seed", type=non_negative_int, default=0, help="random seed: same preset and seed, same bytes (default 0)")
    p.add_argument("--format", dest="fmt", choices=("ros1", "mcap", "sqlite3"), default="ros1",
                   help="ROS 1 .bag (default) or a ROS 2 bag folder with MCAP or sqlite3 storage")
    p.add_argument("--preview", action="store_true", help="also write DIR/preview.png")
    p.add_argument("--width", type=positive_int, metavar="PX", help="override the image width (keeps the field of view)")
    p.add_argument("--height", type=positive_int, metavar="PX", help="override the image height")
    p.add_argument("--fps", type=finite_float(1e-3), help="override the camera frame rate")
    p.add_argument("--duration", type=finite_float(1e-3), metavar="S", help="stop the recording after S seconds")
    p.add_argument("--recording-seed", type=non_negative_int, metavar="N",
                   help="seed of the drive and the sensor noise (default: --seed, which fixes the orchard)")
    p.add_argument("--days-after", type=finite_float(0.0), metavar="DAYS",
                   help="the same orchard DAYS later: fruit grown, some dropped, fewer leaves, the sun moved")
    p.add_argument("--clock-shift", type=finite_float(), metavar="H", help="start H hours later in the day")
    p.add_argument("--far-end", action="store_true", help="drive the corridors in reverse order from the far end")
    p.add_argument("--reverse-rows", action="store_true", help="drive every corridor the other way")
    p.add_argument("--workers", type=non_negative_int, default=0, metavar="N",
                   help="rendering processes (default: one per core, at most two)")
    p.set_defaults(func=cmd_sim)


def cmd_sim(args) -> int:
    from sim import generate, preset, with_overrides, with_recording
    from sim.preview import write_preview

    params = with_overrides(preset(args.preset), width_px=args.width, height_px=args.height, fps=args.fps,
                            max_duration_s=args.duration)
    params = with_recording(params, seed=args.recording_seed, days_after=args.days_after,
                            clock_shift_h=args.clock_shift, start_at_far_end=args.far_end or None,
                            reverse_rows=args.reverse_rows or None)
    res = generate(params, args.out, seed=args.seed, bag_format=args.fmt, workers=args.workers)
    s = res.summary
    v, r, f = s["visibility"], s["reprojection_true_centres_fused_poses"], s["fused_pose_error"]
    print(f"bag:   {res.bag}")
    print(f"truth: {res.truth}")
    print(f"{s['frames']} frames, {s['lidar_scans']} scans, {s['apples']} apples "
          f"({100 * v.get('share_never_visible', 0):.1f} % never labelled)")
    print(f"fused poses: dt mean {f['dt_mean_m']:.3f} m, dR mean {f['dR_mean_deg']:.2f} deg; true centres through "
          f"them: mean {r.get('reproj_mean_px', 0):.1f} px, p90 {r.get('reproj_p90_px', 0):.1f} px")
    if args.preview:
        print(f"preview: {write_preview(res.bag, res.truth, Path(args.out) / 'preview.png')}")
    return 0
