# topview data manifest: cameras, the clip archive, model files, detector/tracker settings, outputs, analytics.
# Relative paths resolve against this file's folder. Validated by topview.io.manifest (pydantic).

# TfL's own camera metadata, merged into the camera table (entries under `cameras:` below win).
camera_metadata:
  tfl_csv: ../shared/data/tfl_cameras/tfl_place_type_jamcam_2020.csv
  tfl_geojson: ../shared/data/tfl_cameras/jamcams.geojson

# Cameras we know more about than TfL publishes (heading, calibration overrides). Values from TfL's metadata;
# add `heading_deg:` or `calibration:` here once surveyed. An entry of a TfL camera needs only its id and what it
# adds (e.g. `- {id: "00001.07355", heading_deg: 170}`): name, lat and lon come from the metadata above.
cameras:
  - id: "00001.03601"
    name: Blackfriars Rd/Stamford St
    lat: 51.5072
    lon: -0.10443
    view: NORTH-Blackfriars Rd
    # A surveyed camera (explicit mode): >= 4 pixels and where they are on the ground, e.g. clicked on an OS map
    # (the numbers below show the format only; they are no survey of this camera):
    # calibration:
    #   image_points: [[52, 270], [300, 262], [231, 121], [120, 125]]
    #   ground_points: [[531560.1, 180390.4], [531571.9, 180385.0], [531580.2, 180428.7], [531566.0, 180431.2]]
    #   ground_crs: EPSG:27700   # or EPSG:4326 with [lon, lat] pairs; unset: metres in a local frame

# The clip archive: a root and a glob, and/or an explicit list of files.
clips:
  archive_root: ../shared/data
  glob: "jamcam_*/**/*.mp4"
  naming: "{date}/{camera_id}/*.mp4"

# Model files, resolved by name: explicit path -> $TOPVIEW_MODELS -> ~/.cache/topview/models -> url (sha256-checked).
models:
  yolox_nano:
    file: yolox_nano_416x416.onnx
    sha256: 695e750a5d5754bb5a8d5325643b59282191a7e7a564e435a415fd3c578eab14
    kind: yolox
  yolov8n_int8:
    file: yolov8n_int8.onnx
    sha256: 83de8f0d2cd521e00ae2b138c340a03dece35b060b3898509bdc69afff417312
    kind: ultralytics
  fastestdet:
    file: FastestDet.onnx
    sha256: 31cb14c017fce347cb4c846ec62fdf00d76bb3beecdf4be21e7116ac67feb880
    kind: fastestdet
  mobilenet_v2_imagenet:
    file: mobilenet_v2_imagenet_features.pt
    sha256: 2f518e773d4402dde55f981ae3078a72ba95c3adccae1d55051a4be844d50197
    kind: torch

detector:
  model: yolox_nano
  score_threshold: 0.05   # low on purpose: ByteTrack's second stage uses the 0.05-0.5 boxes
  nms_iou: 0.45
  batch_size: 8

# Defaults chosen on the labelled JamCam clips (pipelines/evaluate_tracking.py); see README.
tracker:
  name: bytetrack
  high_score: 0.3
  low_score: 0.05
  new_track_score: 0.4
  match_iou: 0.2
  max_age_frames: 60
  interpolate_gap_frames: 40
  # seed_inside_max: {person: 0.6}   # the default: a person box 60% inside a tracked person starts no track
  # class_score_scale: {person: 0.5} # people's scores count double: more people, and more doubled ones
  # extend_tracks: true              # follow moving tracks back and on through unused low boxes (offline)

outputs:
  root: out
  rerun: true
  log_frames: true

analytics:
  grid_cell_m: 1.0
  proximity_threshold_m: 2.0
  min_event_s: 0.2  # the shortest contact event counted: shorter ones are position flicker in crowds

# Sizes the metric scale and the 3D boxes assume (length, width, height in m) over the defaults (car 4.5 x 1.8 x 1.5,
# bus 11 x 2.55 x 4.2, person 0.3 x 0.5 x 1.7, ...). A fleet's own means, where known, e.g. KITTI's cars:
#   class_sizes_m: {car: [3.88, 1.63, 1.53]}
# road_standards: the roads' country, whose marking standards (topview/camera/standards.py) fill in lane_dashes_m
# and lane_width_m where they are not given: GB (Traffic Signs Manual ch. 5: centre, lane and warning lines; used on
# 1 of the 12 352x288 JamCam clips; the lane width stays 3.5 m) or CZ (BrnoCompSpeed: 3 + 6, 6 + 12, 1.5 + 1.5 m
# lines, 3.75 m lanes). None by default, as countries differ. An explicit list wins, an empty one too:
#   road_standards: GB
# lane_dashes_m: the road's broken-line standards, (line, gap) in m, whose period scales the camera along the road
# (topview/camera/dashes.py), e.g. [[3, 6], [6, 12], [1.5, 1.5]]; lane_width_m: the roads' lane width (a camera's
# calibration.lane_width_m wins), 2-5 m; 3.5 m by default.
# motion_vp: follow corner features on the detected vehicles while tracking (optical flow), for the motion VP
# (topview/vp/motion.py); about 1.3 ms a 352x288 frame.
geometry:
  class_sizes_m: {}
  motion_vp: true

# VP training data (pipelines/train_vp.py): our synthetic frames, real JamCam clips labelled by the geometric
# estimators (cameras other than the labelled clips it is evaluated on), and the paper's six datasets (Table
# "Datasets for Training VP Model"), none available here.
datasets:
  - {name: topview synthetic, source: "topview.synth, rendered by train_vp (day / night / rain)", kind: synthetic, images: 20000, split: "80/10/10 by scene", available: true}
  - {name: JamCam clips, source: "TfL JamCam clips; road VP from auto on their tracks and lines, no hand labels", kind: clips, path: ../shared/data/jamcam_clips, frames_per_clip: 48, split: "train only", available: true}
  - {name: London Streetview, source: "Google Street View (paper ref. 49)", images: 46281, split: "80/10/10", available: false}
  - {name: Boston Streetview, source: "Google Street View (paper ref. 49)", images: 38215, split: "80/10/10", available: false}
  - {name: Norway Streetview, source: "Google Street View (paper ref. 49)", images: 84447, split: "80/10/10", available: false}
  - {name: Flickr, source: "paper ref. 50", images: 959, split: "80/10/10", available: false}
  - {name: AVA, source: "paper ref. 50", images: 1315, split: "80/10/10", available: false}
  - {name: TfL London CCTV, source: "paper ref. 51", images: 1359, split: "80/10/10", available: false}
