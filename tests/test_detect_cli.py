"""``orchard eval-detect`` end to end on tiny labelled sets in YOLO, COCO and MOT layouts (and real data)."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml

from schemas import sensors as ss

from pipeline.cli import main
from stages.detect.datasets import load_dataset
from tests.worlds.detect import canopy

ROOT = Path(__file__).resolve().parents[1]
REAL_EVAL = ROOT.parent / "shared" / "data" / "apple_images_applebbch81"

H, W = 200, 260
SCENES = [[(60, 60, 20.0), (180, 120, 20.0)], [(130, 100, 18.0)], [], [(50, 150, 20.0), (200, 50, 22.0)]]
"""apples (cx, cy, r) [px] per image; the third image has none"""


def _cli(capsys, *args):
    capsys.readouterr()
    rc = main(list(map(str, args)))
    out = capsys.readouterr()
    return rc, out.out, out.err


def _images(folder: Path, suffix=".jpg", name=lambda i: f"img{i}"):
    folder.mkdir(parents=True, exist_ok=True)
    for i, apples in enumerate(SCENES):
        cv2.imwrite(str(folder / f"{name(i)}{suffix}"), canopy(H, W, apples, seed=20 + i))


@pytest.fixture
def yolo_set(tmp_path):
    root = tmp_path / "yolo"
    _images(root / "images")
    (root / "labels_yolo").mkdir()
    for i, apples in enumerate(SCENES):
        if apples:  # the empty image has no label file: a background image in YOLO terms
            lines = [f"0 {cx / W:.6f} {cy / H:.6f} {2 * r / W:.6f} {2 * r / H:.6f}" for cx, cy, r in apples]
            (root / "labels_yolo" / f"img{i}.txt").write_text("\n".join(lines) + "\n")
    return root


def test_eval_detect_yolo_with_figures_and_json(yolo_set, tmp_path, capsys):
    figs, out_json = tmp_path / "figs", tmp_path / "m.json"
    rc, out, err = _cli(capsys, "eval-detect", yolo_set, "--diameter-px", 40, "--figures", figs, "--json", out_json)
    assert rc == 0, err
    m = json.loads(out_json.read_text())
    n = sum(len(s) for s in SCENES)
    # every synthetic apple is found and nothing else: P = R = F1 = AP = 1
    assert (m["true_boxes"], m["tp"], m["fp"], m["fn"]) == (n, n, 0, 0)
    assert m["precision"] == m["recall"] == m["f1"] == 1.0
    assert m["ap"] == pytest.approx(1.0)
    assert "AP50 1.000" in out and "precision 1.000" in out
    assert sorted(p.name for p in figs.iterdir()) == [f"img{i}.png" for i in range(len(SCENES))]
    fig = cv2.imread(str(figs / "img0.png"))
    assert fig.shape == (H, W, 3)


def test_coco_and_mot_layouts_read_the_same_boxes(yolo_set, tmp_path, capsys):
    coco = tmp_path / "coco"
    _images(coco / "images")
    images, anns = [], []
    for i, apples in enumerate(SCENES):
        images.append({"id": i + 1, "file_name": f"img{i}.jpg", "width": W, "height": H})
        for cx, cy, r in apples:
            anns.append({"id": len(anns) + 1, "image_id": i + 1, "category_id": 1,
                         "bbox": [cx - r, cy - r, 2 * r, 2 * r], "area": 4 * r * r, "iscrowd": 0})
    (coco / "instances.json").write_text(json.dumps({"images": images, "annotations": anns,
                                                     "categories": [{"id": 1, "name": "apple"}]}))
    mot = tmp_path / "mot"
    _images(mot / "img1", name=lambda i: f"{i + 1:06d}")
    (mot / "gt").mkdir()
    rows = [f"{i + 1},{k + 1},{cx - r},{cy - r},{2 * r},{2 * r},1,1,1.0"
            for i, apples in enumerate(SCENES) for k, (cx, cy, r) in enumerate(apples)]
    (mot / "gt" / "gt.txt").write_text("\n".join(rows) + "\n")
    yolo = load_dataset(yolo_set)
    for other in (load_dataset(coco), load_dataset(mot)):
        assert len(other) == len(yolo)
        for a, b in zip(yolo, other, strict=True):
            np.testing.assert_allclose(a.boxes_px(W, H), b.boxes_px(W, H), atol=1e-3)
    rc, out, _ = _cli(capsys, "eval-detect", mot, "--diameter-px", 40)
    assert rc == 0 and "recall 1.000" in out
    # the twin's way: MOT truth with the frames in a FRAMES artifact (two row groups), no img1/ folder
    frames = tmp_path / "frames.parquet"
    jpegs = [(mot / "img1" / f"{i + 1:06d}.jpg").read_bytes() for i in range(len(SCENES))]
    pq.write_table(ss.FRAMES.table({
        "frame_id": list(range(len(SCENES))), "stamp_ns": list(range(len(SCENES))), "encoding": ["jpeg"] * len(SCENES),
        "width_px": [W] * len(SCENES), "height_px": [H] * len(SCENES), "image": jpegs, "path": [None] * len(SCENES)}),
        frames, row_group_size=2)
    from_frames = load_dataset(mot / "gt" / "gt.txt", frames=frames)
    assert [x.name for x in from_frames] == [f"{i + 1:06d}" for i in range(len(SCENES))]
    for a, b in zip(yolo, from_frames, strict=True):
        np.testing.assert_allclose(a.boxes_px(W, H), b.boxes, atol=1e-3)
    rc, out, _ = _cli(capsys, "eval-detect", mot / "gt" / "gt.txt", "--frames", frames, "--diameter-px", 40,
                      "--stride", 2)
    # frames 1 and 3 (stride 2): 2 + 0 apples, all found
    assert rc == 0 and "(2 images, 2 true boxes" in out and "recall 1.000" in out


def test_fit_score_prints_weights_for_the_config(yolo_set, capsys):
    # add distractors the score must learn to reject: a red pole (a blob with a full ring) in every image
    for f in (yolo_set / "images").iterdir():
        img = cv2.imread(str(f))
        img[10:190, 236:246] = (50, 50, 180)
        cv2.imwrite(str(f), img)
    rc, out, err = _cli(capsys, "eval-detect", yolo_set, "--diameter-px", 40, "--fit-score")
    assert rc == 0, err
    doc = yaml.safe_load(out)
    w = doc["detect"]["color"]["score_weights"]
    assert len(w) == 7
    assert "best F1 at 0.55" in out  # the bias shift puts the fit set's F1-optimal threshold on 0.55


def test_errors_are_one_line(tmp_path, capsys):
    rc, _, err = _cli(capsys, "eval-detect", tmp_path / "absent")
    assert rc == 1 and "does not exist" in err
    bad = tmp_path / "bad"
    (bad / "images").mkdir(parents=True)
    cv2.imwrite(str(bad / "images" / "a.jpg"), np.zeros((8, 8, 3), np.uint8))
    (bad / "images" / "a.txt").write_text("0 0.5 0.5 x\n")
    rc, _, err = _cli(capsys, "eval-detect", bad)
    assert rc == 1 and "a.txt:1" in err
    rc, _, err = _cli(capsys, "eval-detect", bad, "--conf", 2)
    assert rc == 1 and "conf_threshold" in err


def test_real_evaluation_images(capsys, tmp_path):
    if not REAL_EVAL.exists():
        pytest.skip(f"real sample data not available at {REAL_EVAL} (see ../shared/data/README.md)")
    out_json = tmp_path / "m.json"
    rc, out, err = _cli(capsys, "eval-detect", REAL_EVAL, "--limit", 4, "--json", out_json)
    assert rc == 0, err
    m = json.loads(out_json.read_text())
    assert m["images"] == 4 and m["true_boxes"] > 0
    assert m["tp"] > 0  # the ripening apples of the real tiles are found, not only synthetic ones


@pytest.mark.slow  # a twin generated, ingested and evaluated through the CLI
def test_eval_detect_on_a_twin_folder(tmp_path, capsys):
    """A folder written by ``orchard sim``: frames from its bag (through ingest), truth from its MOT file."""
    pytest.importorskip("sim.recording")
    out = tmp_path / "twin"
    rc, _, err = _cli(capsys, "-q", "sim", "tiny", "--out", out, "--duration", 5, "--workers", 1)
    assert rc == 0, err
    gt = np.loadtxt(out / "truth" / "mot" / "gt" / "gt.txt", delimiter=",", ndmin=2)
    n_frames = int(next(line.split("=")[1] for line in (out / "truth" / "mot" / "seqinfo.ini").read_text().split()
                        if line.startswith("seqLength=")))
    out_json = tmp_path / "m.json"
    rc, text, err = _cli(capsys, "eval-detect", out, "--backend", "color", "--json", out_json)
    assert rc == 0, err
    m = json.loads(out_json.read_text())
    assert m["images"] == n_frames and m["true_boxes"] == len(gt)
    assert "from camera" in text  # fx of the bag's CameraInfo sets the expected apple size
    assert m["tp"] > 0


def test_config_file_bare_section_or_run_config(yolo_set, tmp_path, capsys):
    bare = tmp_path / "bare.yaml"
    bare.write_text("backend: color\nconf_threshold: 0.99\ncolor:\n  apple_diameter_px: 40\n")
    run = tmp_path / "run.yaml"
    run.write_text("description: x\ningest: {}\ndetect:\n  backend: color\n  conf_threshold: 0.99\n  color:\n"
                   "    apple_diameter_px: 40\n")
    for f in (bare, run):
        rc, out, err = _cli(capsys, "eval-detect", yolo_set, "--config", f)
        assert rc == 0, err
        assert "at score >= 0.99" in out and "expected apple diameter 40.0 px, from config" in out
    typo = tmp_path / "typo.yaml"
    typo.write_text("conf_treshold: 0.5\n")
    rc, _, err = _cli(capsys, "eval-detect", yolo_set, "--config", typo)
    assert rc == 1 and "conf_treshold" in err


@pytest.mark.parametrize("run", ["demo", "calib"])
def test_eval_detect_reads_a_run_configs_committed_model(yolo_set, tmp_path, capsys, run):
    """The twin runs name the committed model as ${PROJECT}/...; eval-detect --config resolves it as `orchard run`
    does (the README's `orchard eval-detect DATASET --config data/runs/demo.yaml`)."""
    out_json = tmp_path / "m.json"
    rc, _, err = _cli(capsys, "eval-detect", yolo_set, "--config", ROOT / "data" / "runs" / f"{run}.yaml",
                      "--json", out_json)
    assert rc == 0, err
    m = json.loads(out_json.read_text())
    assert m["backend"] == "onnx"
    assert Path(m["config"]["onnx"]["model_path"]) == ROOT / "stages" / "detect" / "weights" / "apple_det_512x320.onnx"
