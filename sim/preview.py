"""A one-page picture of a generated recording, read back from its bag and truth folder.

Left: top-down ENU map (canopy walls, trees, apples coloured by whether they
were ever labelled, true camera track, GNSS fixes with degraded ones marked).
Top right: one image decoded from the bag with its truth boxes (labelled:
green, visible but below the annotation rule: yellow) and projected centres.
Bottom right: the per-apple labelled-frame histogram and the key statistics.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from schemas.errors import InputDataError
from schemas.ground_truth import read_scene, read_truth

log = logging.getLogger(__name__)


def read_image(bag: Path, topic: str, index: int) -> np.ndarray:
    """The ``index``-th image (stamp order) of ``topic`` in a bag, as RGB ``uint8``."""
    import cv2
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    with AnyReader([Path(bag)], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as r:
        conns = [c for c in r.connections if c.topic == topic]
        for i, (c, _, raw) in enumerate(r.messages(connections=conns)):
            if i == index:
                msg = r.deserialize(raw, c.msgtype)
                img = cv2.imdecode(np.asarray(msg.data, np.uint8), cv2.IMREAD_COLOR)
                return img[:, :, ::-1]
    raise InputDataError(f"{bag}: topic {topic} has no image number {index}")


def write_preview(bag: Path, truth: Path, out: Path, frame: int | None = None) -> Path:
    """Draw the preview figure of a recording into ``out`` (PNG) and return its path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon, Rectangle

    scene = read_scene(truth)
    summary = _read_summary(truth)
    apples = read_truth(truth, "apples").to_pydict()
    trees = read_truth(truth, "trees").to_pydict()
    rows = read_truth(truth, "rows").to_pydict()
    cams = read_truth(truth, "camera_poses").to_pydict()
    gnss = read_truth(truth, "gnss").to_pydict()
    frame = int(summary.get("preview_frame", 0)) if frame is None else frame
    fb = _frame_boxes(truth, frame).to_pydict()
    img = read_image(bag, scene["topics"]["image"], frame)

    fig = plt.figure(figsize=(16, 9), dpi=110)
    ax = fig.add_axes([0.04, 0.07, 0.40, 0.86])
    az = np.radians(rows["azimuth_deg"][0])
    along = np.array([np.sin(az), np.cos(az)])
    across = np.array([-along[1], along[0]])
    for k in range(len(rows["row_id"])):
        a = np.array([rows["start_x_m"][k], rows["start_y_m"][k]]) - 0.5 * along
        b = np.array([rows["end_x_m"][k], rows["end_y_m"][k]]) + 0.5 * along
        h = rows["thickness_m"][k] / 2 * across
        fc = "#9fd49f" if rows["fruit_row"][k] else "#d9ead3"
        ax.add_patch(Polygon([a - h, b - h, b + h, a + h], closed=True, fc=fc, ec="#5b8c5b", lw=0.5, zorder=1))
        ax.annotate(f"row {rows['row_id'][k]}", a - h - 1.2 * along, fontsize=6, ha="center", color="#2f4f2f")
    ax.plot(trees["x_m"], trees["y_m"], "+", color="#6b4f2a", ms=3, mew=0.6, zorder=2)
    seen = np.asarray(apples["visible_ever"], bool)
    ax_x, ax_y = np.asarray(apples["x_m"]), np.asarray(apples["y_m"])
    ax.scatter(ax_x[~seen], ax_y[~seen], s=2, c="#555555", lw=0, zorder=3, label="apple, never labelled")
    ax.scatter(ax_x[seen], ax_y[seen], s=2, c="#d62020", lw=0, zorder=3, label="apple, labelled in >= 1 frame")
    ax.plot(cams["x_m"], cams["y_m"], "-", color="#1f5fbf", lw=0.8, zorder=4, label="true camera track")
    ax.plot(cams["x_m"][frame], cams["y_m"][frame], "o", color="#1f5fbf", ms=6, zorder=5, label=f"frame {frame}")
    gx = np.asarray(gnss["true_x_m"]) + np.asarray(gnss["error_e_m"])
    gy = np.asarray(gnss["true_y_m"]) + np.asarray(gnss["error_n_m"])
    deg = np.asarray(gnss["episode"]) == "degraded"
    ax.plot(gx[~deg], gy[~deg], ".", color="#222222", ms=1.2, zorder=4, label="GNSS fix (RTK)")
    ax.plot(gx[deg], gy[deg], ".", color="#ff8c00", ms=2.5, zorder=4, label="GNSS fix (degraded)")
    ax.set_aspect("equal")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    o = scene["origin"]
    ax.set_title(f"{scene['preset']} (seed {scene['seed']}): ENU at {o['latitude_deg']:.4f}, {o['longitude_deg']:.4f}",
                 fontsize=10)
    ax.legend(loc="lower right", fontsize=7, markerscale=3, framealpha=0.9)

    ax2 = fig.add_axes([0.48, 0.40, 0.50, 0.55])
    ax2.imshow(img)
    for i in range(len(fb["apple_id"])):
        if fb["x1_px"][i] is None:
            continue
        x1, y1, x2, y2 = fb["x1_px"][i], fb["y1_px"][i], fb["x2_px"][i], fb["y2_px"][i]
        col = "#00ff40" if fb["labelled"][i] else "#ffd000"
        ax2.add_patch(Rectangle((x1, y1), x2 - x1, y2 - y1, fill=False, ec=col, lw=0.8 if fb["labelled"][i] else 0.5))
    lab = np.asarray(fb["labelled"], bool)
    ax2.plot(np.asarray(fb["u_px"])[lab], np.asarray(fb["v_px"])[lab], ".", color="#00e5ff", ms=2)
    ax2.set_title(f"frame {frame}: {int(lab.sum())} labelled apples (green), visible below the rule (yellow), "
                  "true centres (cyan)", fontsize=9)
    ax2.set_axis_off()

    ax3 = fig.add_axes([0.50, 0.07, 0.22, 0.26])
    nv = np.asarray(apples["n_frames_visible"])
    ax3.hist(nv, bins=np.arange(0, max(int(nv.max()) + 2, 3)), color="#d62020")
    ax3.set_xlabel("frames in which an apple is labelled")
    ax3.set_ylabel("apples")
    ax4 = fig.add_axes([0.75, 0.05, 0.24, 0.30])
    ax4.set_axis_off()
    ax4.text(0, 1, _summary_text(summary), va="top", family="monospace", fontsize=7.5)
    out = Path(out)
    fig.savefig(out)
    plt.close(fig)
    log.info("preview written to %s", out)
    return out


def _frame_boxes(truth: Path, frame: int):
    """The truth boxes of one frame (read with a filter: the table of a long run is large)."""
    import pyarrow.parquet as pq

    from schemas.ground_truth import BOXES, truth_path

    path = truth_path(truth, "boxes")
    return BOXES.validate(pq.read_table(path, filters=[("frame_id", "=", frame)]), str(path))


def _read_summary(truth: Path) -> dict:
    import json

    from schemas.ground_truth import truth_path

    return json.loads(truth_path(truth, "summary").read_text())


def _summary_text(s: dict) -> str:
    v, r, f = s["visibility"], s["reprojection_true_centres_fused_poses"], s["fused_pose_error"]
    lines = [f"frames {s['frames']}, {s['duration_s']:.0f} s, scans {s['lidar_scans']}",
             f"apples {s['apples']} (fruit rows {s['apples_fruit_rows']})",
             f"never labelled {100 * v.get('share_never_visible', 0):.1f} %",
             f"labelled frames/apple: median {v.get('visible_frames_median', 0):.0f}, "
             f"p90 {v.get('visible_frames_p90', 0):.0f}",
             "fused pose error:",
             f"  dt mean {f['dt_mean_m']:.3f} m, p90 {f['dt_p90_m']:.3f} m",
             f"  dR mean {f['dR_mean_deg']:.2f} deg, p90 {f['dR_p90_deg']:.2f} deg",
             "true centres through fused poses:",
             f"  mean {r.get('reproj_mean_px', 0):.1f} px, p90 {r.get('reproj_p90_px', 0):.1f} px"]
    d = s.get("reprojection_dlt_fused_poses")
    if d and "reproj_mean_px" in d:
        lines += ["DLT points through fused poses:",
                  f"  mean {d['reproj_mean_px']:.1f} px, p90 {d['reproj_p90_px']:.1f} px"]
    return "\n".join(lines)
