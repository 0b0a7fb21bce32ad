# A later date of a twin block for `orchard changes` (issue 11, item 5): the pipeline settings are calib's.
description: "Calibration twin 20 days later (orchard seed 1, recording seed 101, first 60 s): for choosing the across-dates matching, with calib as its first date"
simulate:
  preset: demo
  seed: 1
  recording_seed: 101
  days_after: 20
  max_duration_s: 60
ingest:
  source:
    kind: synthetic
georef:
  # the twin's GNSS antenna sits on the mast: 5 cm right, 55 cm above and 30 cm behind the camera
  # (camera optical frame: x right, y down, z forward; sim.params RigParams.lever_arm_m)
  lever_arm_m: [0.05, -0.55, -0.30]
detect:
  # the colour detector, not the trained one (stages/detect/weights, the Vacaria run's): on this twin the trained
  # network finds more boxes (box recall 0.42 -> 0.63) but the pipeline does worse with it, on calib (seed 1):
  # apples with a landmark 77.3 -> 79.2 %, spurious landmarks 57 -> 193, second landmarks 219 -> 265, count
  # error -0.9 -> +15.0 %, mass error +3.9 -> -15.2 % (`backend: onnx`, model_path
  # ${PROJECT}/stages/detect/weights/apple_det_512x320.onnx, input_size 512, input_height 320, conf_threshold 0.4,
  # track.points.min_query_score 0.5)
  # the colour detector splits a partly hidden apple's blush into discs and can return two boxes on one apple
  # that overlap by IoU 0.3-0.45, which the paper's NMS at 0.45 (made for YOLO) keeps, and the tracker then
  # follows one apple twice. Chosen on the calibration twin (data/runs/calib.yaml, seed 1), not on this one:
  # second landmarks of an apple 274 -> 248, apples found 1017 -> 1013; twin precision 0.933 -> 0.955 and
  # recall 0.525 -> 0.513 at IoU 0.3 (`orchard eval-detect`)
  nms_iou: 0.3
track:
  points:
    # the paper queries every 10 frames at 30 fps (0.33 s); the demo records at 12 fps
    query_interval_frames: 4
    # and a track followed by flow alone ends after one query interval, as at the paper's 10 frames; on the
    # calibration twin (seed 1) this took second landmarks of an apple 248 -> 226 and apples found 1013 -> 1016
    max_undetected_frames: 4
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
    # the colour detector's boxes on the twin (issue 12, item 3): every measured view sizes the apple (the
    # paper's 15 largest boxes favour boxes measured too large), each scaled by the detector's score response
    # and divided by its box-to-silhouette ratio at score 1. Chosen on the calibration twin (seed 1), identity-
    # paired radius MAE / bias (`python -m bench.sizing calib`): the run's own within-apple slope (0.84) with
    # box_scale 1.1: 5.32 / +0.04 mm; that slope is diluted by the score's own noise, and the pair fitted on
    # calib is steeper: slope 1.4 / 1.5 / 1.6 at box_scale 1.21 / 1.22 / 1.25 give 4.74 / 4.70 / 4.74 mm, bias
    # -0.20 / +0.07 / -0.22 mm, visible mass -1.9 / +0.6 / -1.1 % (the paper's sizing: 7.24 / +0.09 mm, +1.65 %)
    top_views: 50
    score_slope: 1.5
    box_scale: 1.22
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
  # the demo's semantic settings (data/runs/demo.yaml), so that the calibration twin scores the configuration
  # the demo runs
  fusion:
    frame_stride: 3
    box_mask: box
    # Chosen on the tuning twins semtune (seed 1001) and calib (seed 1), never on this one (issue 13):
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
    relabel: unlabelled
  completion:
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
