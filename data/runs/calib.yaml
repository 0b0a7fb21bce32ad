# The calibration twin: the demo's block design on another orchard (seed 1). Every pipeline setting of the twin
# runs is chosen here, against this twin's truth, and written below with the sweep that chose it; the demo and the
# across-dates twins extend this file and change only what they simulate (never tuned on the demo's truth).
description: "Calibration twin: the demo run with seed 1, for choosing parameters (never the evaluation)"
simulate:
  preset: demo
  seed: 1
ingest:
  source:
    kind: synthetic
georef:
  # the twin's GNSS antenna sits on the mast: 5 cm right, 55 cm above and 30 cm behind the camera
  # (camera optical frame: x right, y down, z forward; sim.params RigParams.lever_arm_m)
  lever_arm_m: [0.05, -0.55, -0.30]
detect:
  # the project's trained detector (stages/detect/weights/MODEL_CARD.md, trained on twin orchards 1002-1004 and
  # the real training photos, never on the demo or on this twin), exported for the twin's 512x320 frames. Chosen on the
  # calibration twin (seed 1, `python -m bench.samepass calib --variants ...`, identity evaluation), against the
  # colour detector (apples with a landmark 78.9 %, second landmarks 14.2 %, spurious 0.4 %, visible count -6.6 %):
  # conf 0.40 with the tracker's births from 0.55: 83.7 / 14.3 / 0.8 %, count -0.4 %; conf 0.44: 82.6 / 14.7 /
  # 0.7 %; births from 0.52: 86.8 / 16.8 / 1.2 %, count +7.2 %; from 0.50: 88.7 / 18.7 / 1.5 %, count +13.3 %.
  # More births find more apples, and more of them twice: the second landmarks are mostly the other row side's
  # (issue 11), which merging the sides would not yet remove safely (merged at births 0.50: 82.7 % found).
  # `backend: color` is the weights-free colour detector
  backend: onnx
  onnx:
    model_path: ${PROJECT}/stages/detect/weights/apple_det_512x320.onnx
    input_size: 512
    input_height: 320
  conf_threshold: 0.4
  # the colour detector split a partly hidden apple's blush into two boxes overlapping by IoU 0.3-0.45, which
  # the paper's NMS at 0.45 kept; the trained network's settings above were chosen with NMS at 0.3
  nms_iou: 0.3
track:
  points:
    # the paper queries every 10 frames at 30 fps (0.33 s); the demo records at 12 fps
    query_interval_frames: 4
    # and a track followed by flow alone ends after 2 frames (0.17 s): a track that coasts longer drifts onto a
    # neighbouring apple or a leaf, and its landmark blends them. On the calibration twin (seed 1), with the
    # switch split of refine: 4 -> 2 frames took recall of visible apples 84.3 -> 84.8 %, second landmarks
    # 14.5 -> 12.2 % and landmarks on no apple 0.8 -> 0.2 % (`python -m bench.samepass calib --variants stored
    # 'u4={"track": {"points": {"max_undetected_frames": 4}}}'`; 1 frame: 84.3 %, 12.1 %, 0 %)
    max_undetected_frames: 2
refine:
  # the paper's 5 cm landmark prior holds each landmark at its DLT point, which was triangulated through the
  # drifting fused poses, and so holds the drift itself in place: on the twin, with ground-truth tracks, pose
  # APE goes 0.276 -> 0.264 m and 3.17 -> 3.24 deg; at 1 m the reprojection factors correct the drift
  # (0.276 -> 0.140 m, 3.17 -> 1.90 deg; `python bench/refine.py --demo data/artifacts/demo/simulate/work`).
  landmark_prior_sigma_m: 1.0
  # the paper's 1 cm per frame between the fused poses claims their displacement far better than it is: on the
  # calibration twin (seed 1) the fused displacement over 36-120 frames (3-10 s) was off by 0.19-0.36 m, a
  # random walk of 3.2-3.3 cm per frame, not 1 cm (0.3 deg per frame for the rotation holds). GTSAM measures the
  # translation in the first pose's camera frame, so the overconfident factors turn the refined rotations to
  # follow the fused positions' drift. At 3 cm on calib: rotation APE 2.28 -> 1.88 deg, translation 0.051 ->
  # 0.052 m, landmark error median 0.067 -> 0.063 m (`python -m bench.refine_rotation calib`, which prints
  # that error growth; tests/test_refine_between.py isolates the fault)
  between_translation_sigma_m: 0.03
yieldmap:
  size:
    # the trained detector's boxes on the twin (issue 12, item 3): every measured view sizes the apple (the
    # paper's 15 largest boxes favour boxes measured too large), each scaled to score 1 by the run's own
    # within-apple slope of the view radius on the score (no truth; 0.38 on calib) and divided by the boxes'
    # size over the visible silhouette at score 1. Chosen on the calibration twin (seed 1), identity-paired
    # radius MAE / bias and visible mass (`python -m bench.sizing calib`): box_scale 1.00 / 1.04 / 1.06 / 1.08:
    # 4.28 / 3.89 / 3.83 / 3.86 mm, bias +1.38 / -0.17 / -0.90 / -1.62 mm, mass +10.0 / -1.8 / -7.1 / -12.2 %;
    # the 15 largest boxes at 1.06: 4.08 mm; a fixed slope 0.6 at 1.10: 4.03 mm, +1.17 mm; the paper's sizing
    # 4.52 mm, -3.28 mm, -23.3 %; the colour detector's settings (slope 1.5, scale 1.22) +11.6 mm on these boxes
    top_views: 50
    box_scale: 1.04
  rows:
    # the twin's planting plan numbers rows from the block's east edge (sim.layout: row r + 1 lies to the left
    # of the rows' direction, NNE at 12 deg, so westwards) and trees from the rows' south end; row 1 is a
    # pollinator row, so the first (easternmost) fruit row is row 2. A grower states both of the block; with
    # them, inferred ids are the field's. `orchard sim-layout` writes the whole plan as a layout file.
    origin_corner: south-east
    first_row_id: 2
  grades:
    # the block's fruit-size spread as a packing house's records give it: the twin's design (sim preset demo:
    # diameter sd 7 mm on a mean of 80 mm, CV 0.0875), not measured from its truth; the summary then also gives
    # the grade distribution with the measurement noise removed
    fruit_cv: 0.0875
semantic:
  fusion:
    # a detection's fruit evidence is its score clamped to [min_confidence, 0.95]: the trained detector's scores
    # (0.40-0.85, median ~0.55) are not the colour detector's (median 0.89), so at the paper's 0.55 its boxes
    # weighed little against the leaves. Every box above the detector's threshold counts as a confident one.
    # Chosen on the calibration twin (seed 1; label IoU against the twin's per-return labels, fruit / mIoU
    # after smoothing): 0.55: 29.8 / 78.3 %; 0.75: 39.4 / 81.0 %; 0.85: 44.0 / 82.3 %; 0.90: 45.0 / 82.6 %;
    # 0.94: 45.2 / 82.7 %; boxes and fruit pixels both counting (box_excludes_pixels false): 37.3 / 80.4 %
    min_confidence: 0.9
    # the demo drives at 1.4 m/s and records at 12 fps: consecutive frames are 12 cm apart and see nearly the same
    # points; every third frame (35 cm, still ~6 views of each canopy point) keeps the stage's share of
    # `make yield-map` small (a run-time choice, not tuned on a twin's truth)
    frame_stride: 3
    # the colour segmenter misses the darker half of a lit apple, so the paper's box-prompted mask leaves most fruit
    # points without fruit evidence; the whole box, cut by the 3D box constraint, carries it. On the tuning twin
    # (data/runs/semtune.yaml, seed 1001): fruit IoU 9.4 -> 19.9 %, mIoU 38.1 -> 40.6 %
    box_mask: box
    # Chosen on the tuning twins semtune (seed 1001) and calib (seed 1), never on the demo (issue 13):
    # a 6 px z-buffer cell (3-5 cm at 2 m, fx 256 px) let a leaf at its edge hide the visible fruit and bark
    # beside it, so the depth check cost mIoU (ablation 43.5 -> 40.2 on semtune); 3 px is ~2 cm at 2 m, the
    # map's voxel, and the depth check then adds (43.5 -> 43.8)
    zbuffer_cell_px: 3
    # fruit-coloured pixels outside the detection boxes add fruit evidence (apples the detector missed), and the
    # shaded half of an apple counts as fruit from redness 0.15 (bark is ~0.07): semtune fruit IoU 33.1 -> 35.2
    pixel_fruit: true
  segmenter:
    color:
      fruit_redness: 0.15
  grid:
    # the paper relabels every point of a dominated column, which at 1 m erases fruit and wood (1-2 % of a canopy
    # column); relabelling only the points without camera evidence keeps them. Tuning twin: mIoU 35.5 -> 38.3 %
    relabel: unlabelled
  completion:
    # most map points lie outside every frame's view (the row's far face, the next row, the canopy's inside
    # hidden by the depth check) and stayed unlabelled, a miss of every class: they take the most common camera
    # label of their height band; every non-fruit point below 0.5 m is wood (the clear trunk) and below 0.1 m
    # ground (furrows the cloth filter bridged). Tuned on the twins, never on the demo: semtune (seed 1001) mIoU
    # 43.4 -> 60.4 %, calib (seed 1) 41.7 -> 55.4 % (bench.semantic --score: the ablation's completion row)
    enabled: true
    trunk_height_m: 0.5
    ground_height_m: 0.1
  reflectance:
    # the LiDAR's return intensity (near-infrared reflectance: leaf bright, bark dark, fruit between, as in the
    # twin's sensor model) rules out the classes whose band it is outside, after the smoothing (which would
    # erase thin wood again); soil reflects like bark, so a wood point below 0.3 m in the soil band is ground.
    # Bands from the twins' returns (semtune: bark 58-95, leaf 106-175, fruit 77-127, soil 42-70, 1st-99th
    # percentiles): with the settings above, semtune mIoU 61.2 -> 80.7 %, calib 57.3 -> 79.4 %
    enabled: true
    wood: [0, 96]
    leaf: [96, 65536]
    fruit: [77, 128]
    # where two bands overlap (bark and fruit 77-96, leaf and fruit 96-128) an out-of-band point takes wood or leaf
    # before fruit, whatever the map's label counts: with the IMU-refined poses the camera labels more fruit than
    # wood and the map's own order sent the bark band's upper half to fruit (calib wood IoU 85 -> 55 %)
    prefer: [wood, leaf, fruit]
    ground: [0, 72]
    ground_max_height_m: 0.3
  clusters:
    # the paper's 30 points and 3 cm least radius are for a dense coloured map; at 2 cm voxels an apple the LiDAR
    # saw holds about 14 points of this map, so DBSCAN at 5 cm / 30 points finds a few percent of them. Chosen on
    # the twins, never on the demo: semtune 18 -> 47 clusters for 425 mapped apples (precision 0.89 -> 0.74, recall
    # 0.04 -> 0.08); calib 105 -> 305 for 1557 (count error 93 -> 80 %, precision 0.41 -> 0.30, recall 0.03 -> 0.06)
    eps_m: 0.03
    # with the intensity bands the fruit points are cleaner, and half the mapped apples hold under 10 points:
    # 3 points and a 5 mm least radius (a speck of one voxel is no fruit) count more of them. semtune: 51 -> 123
    # clusters for 425 mapped apples (count error 88 -> 71 %, precision 0.86 -> 0.63, recall 0.10 -> 0.18)
    min_points: 3
    min_radius_m: 0.005
    # the LiDAR sees a fruit's near face, whose centroid lies ~r / 2 = 2 cm in front of the centre (r ~ 4 cm):
    # semtune precision within 5 cm 0.78 -> 0.86 at the same count
    centre_offset_m: 0.02
branches:
  # with the reflectance bands above the semantic map's wood labels are good enough to drop its leaf points:
  # on calib (tuning twin) recall of observed cylinders 6-10 / 11-20 / 21-40 / 41-94 mm 0.4 / 0.3 / 0.0 / 3.5 ->
  # 16.9 / 29.5 / 39.9 / 86.1 %, Chamfer 145 -> 64 mm, precision 61 %, 91 clearance pairs (was 1)
  # (python -m bench.branches --run calib --no-speed --set use_wood_labels=true)
  use_wood_labels: true
  # the learned token mixer (stages/branches/weights/MODEL_CARD.md, trained on twins 1000-1013) adds branch-like
  # tokens and moves the ones it is sure of onto their branch's axis. Held-out twins 2000-2005 (true-pose maps),
  # geometric -> mixer: recall 6-10 / 11-20 / 21-40 / 41-94 mm 40.6 / 53.6 / 73.6 / 96.8 -> 52.5 / 59.6 / 79.3 /
  # 97.9 %, Chamfer 35.1 -> 26.5 mm, precision 98.2 -> 97.1 %, radius MAE 7.3 -> 4.3 mm, clearance MAE 28.9 ->
  # 24.8 mm, unsafe 8.9 -> 6.1 %; calib: 16.9 / 29.5 / 39.9 / 86.1 -> 20.0 / 36.5 / 49.6 / 93.2 %, Chamfer 63.6 ->
  # 58.0 mm, precision 61.2 -> 59.1 %, clearance MAE 49.0 -> 43.9 mm, unsafe 8.8 % both (bench/branches_mixer.md)
  labeller: mixer
