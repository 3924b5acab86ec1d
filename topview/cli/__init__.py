"""``topview`` command line. Each sub-command is a thin shell over a library function; the commands live in
:mod:`topview.cli.batch` (run, synth, nightly, archive), :mod:`topview.cli.geometry` (vp, camera, calibrate) and
:mod:`topview.cli.analytics` (analytics, report), what they read in :mod:`topview.cli.inputs`."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from topview import __version__
from topview.camera.standards import ROAD_STANDARDS
from topview.cli.analytics import cmd_analytics, cmd_report
from topview.cli.batch import cmd_archive, cmd_nightly, cmd_run, cmd_synth
from topview.cli.geometry import cmd_calibrate, cmd_camera, cmd_vp

EPILOG = """examples:
  topview run clip.mp4 --out out/                       # YOLOX-Nano + ByteTrack, writes out/<camera>/<clip>/
  topview run clip.mp4 --tracker deepsort --max-frames 100
  topview run clip.mp4 --detector replay:gt.txt         # replay boxes from a MOT file instead of detecting
  topview synth --out synth/ --seed 3 --weather night   # a synthetic clip with exact ground truth
  rerun out/<camera>/<clip>/recording.rrd               # inspect the result in the Rerun viewer
  topview analytics positions.parquet --camera 00001.03601 --out gis/   # occupancy, 2 m contacts, GeoPackage
  topview report --manifest data_manifest.yaml --date 2019-06-28 --out report/

Model files are found by name: --detector path, then $TOPVIEW_MODELS, then ~/.cache/topview/models.
"""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="topview", description="Georeferenced bird's-eye view of road users "
                                     "from uncalibrated traffic CCTV clips (TfL JamCam).",
                                     epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"topview {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="detect and track road users in clips; write tracks and a Rerun recording",
                         epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    run.add_argument("clips", nargs="+", metavar="CLIP", help="video file(s), e.g. a TfL JamCam .mp4")
    run.add_argument("--manifest", type=Path, default=Path("data_manifest.yaml"),
                     help="cameras, models and settings (default: ./data_manifest.yaml)")
    run.add_argument("--out", type=Path, default=None,
                     help="output root (default: the manifest's outputs.root, ./out unless it says otherwise)")
    run.add_argument("--detector", default=None,
                     help="model name from the manifest, an .onnx path, or replay:FILE.txt (MOT boxes)")
    run.add_argument("--tracker", choices=["bytetrack", "deepsort"], default=None,
                     help="tracker (default: the manifest's, bytetrack)")
    run.add_argument("--max-frames", type=int, default=None, help="stop after N frames")
    run.add_argument("--no-rerun", action="store_true", help="skip the .rrd recording")
    run.add_argument("--no-frames", action="store_true", help="log boxes but not the video in the recording")
    run.add_argument("--blur-people", action="store_true", help="log a copy of the video with people blurred")
    run.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    run.set_defaults(func=cmd_run)

    syn = sub.add_parser("synth", help="render a synthetic street-camera clip with exact ground truth")
    syn.add_argument("--out", type=Path, required=True, help="folder for the clip and its truth files")
    syn.add_argument("--seed", type=int, default=0, help="scene seed: camera, layout and road users")
    syn.add_argument("--frames", type=int, default=250, help="frames at 25 fps (default 250: 10 s)")
    syn.add_argument("--size", default="352x288", help="WIDTHxHEIGHT (default 352x288, like JamCam)")
    syn.add_argument("--weather", choices=["day", "night", "rain"], default="day")
    syn.set_defaults(func=cmd_synth)

    vp = sub.add_parser("vp", help="estimate the road vanishing point and the horizon of a still or a clip")
    vp.add_argument("input", metavar="IMAGE_OR_CLIP")
    vp.add_argument("--method", choices=["cnn", "lines", "tracks", "motion", "auto"], default="auto",
                    help="cnn: the paper's regressor; lines: LSD + RANSAC; tracks: vehicle box trajectories (clips); "
                         "motion: features followed on the vehicles (clips); auto: all evidence combined (default)")
    vp.add_argument("--manifest", type=Path, default=Path("data_manifest.yaml"))
    vp.add_argument("--max-frames", type=int, default=None, help="frames to track for tracks/motion/auto")
    vp.add_argument("--pool", nargs="+", metavar="CLIP", default=None,
                    help="more clips of the same camera (same view): their trajectories are pooled with the input's; "
                         "for a still, more stills of its view: their lined-up median is estimated on")
    vp.add_argument("--photo", action="store_true",
                    help="a handheld photograph, not a street camera: no looking-down prior (near-vertical lines "
                         "meeting above the centre are a zenith, the horizon may lie below the centre) and the "
                         "horizon leans on the zenith at a focal length of the image width (as York Urban is scored)")
    vp.add_argument("--json", action="store_true", help='print {"vp": [x, y], "horizon": [a, b, c], ...}')
    vp.set_defaults(func=cmd_vp)

    cam = sub.add_parser("camera", help="estimate the camera (focal length, height, tilt, roll, scale) of a still or "
                                        "a clip; map image points to ground metres")
    cam.add_argument("input", metavar="IMAGE_OR_CLIP")
    cam.add_argument("--mode", choices=["metric", "paper", "explicit"], default=None,
                     help="metric: automatic, in metres (default); paper: the paper's VP trapezoid with manual z/x; "
                          "explicit: the manifest's surveyed homography or point pairs")
    cam.add_argument("--manifest", type=Path, default=Path("data_manifest.yaml"))
    cam.add_argument("--camera", default=None, help="camera id (default: parsed from the file name)")
    cam.add_argument("--max-frames", type=int, default=None)
    cam.add_argument("--to-ground", nargs="+", metavar="X,Y",
                     help="image points to map to ground metres (the BEV; a surveyed camera: the survey's frame, "
                          "the national grid for one with calibration.ground_crs)")
    cam.add_argument("--lane-width", type=float, default=None, metavar="M",
                     help="lane width of the road in metres where its standard is known (default: the camera's "
                          "calibration.lane_width_m, else the manifest's geometry.lane_width_m or its road "
                          "standards', else 3.5); it scales a still's lane markings")
    cam.add_argument("--road-standards", default=None, metavar="COUNTRY", type=str.upper,
                     choices=sorted(ROAD_STANDARDS),
                     help="the road's country, whose marking standards (broken lines, lane width) the still is read "
                          f"against: {', '.join(sorted(ROAD_STANDARDS))} (default: the manifest's "
                          "geometry.road_standards, else none); --lane-dashes and --lane-width win over it")
    cam.add_argument("--lane-dashes", nargs="+", metavar="LINE,GAP", default=None,
                     help="the road's broken-line standards in metres, e.g. 3,6 6,12 1.5,1.5 on Czech roads "
                          "(default: the manifest's geometry.lane_dashes_m, else none); their period scales the "
                          "camera along the road")
    cam.add_argument("--pool", nargs="+", metavar="CLIP", default=None,
                     help="more clips of the same camera (same view): trajectories and road-user sizes pooled; for "
                          "a still, more stills of its view (TfL's JamCam images): their lined-up median and the "
                          "road users of each")
    cam.add_argument("--save", action="store_true",
                     help="write the metric camera into the camera's manifest entry; later runs of the camera use "
                          "it instead of calibrating each clip alone")
    cam.add_argument("--json", action="store_true", help="one line of JSON")
    cam.set_defaults(func=cmd_camera)

    def analytics_options(p):
        p.add_argument("--threshold", type=float, default=None, help="proximity threshold in metres (default: "
                       "the manifest's analytics.proximity_threshold_m, 2.0)")
        p.add_argument("--cell", type=float, default=None, help="occupancy cell size in metres (default 1.0)")
        p.add_argument("--min-event", type=float, default=None, metavar="S",
                       help="shortest contact event counted, in seconds (default: the manifest's "
                            "analytics.min_event_s, 0.2; shorter ones are position flicker; 0 counts every one)")
        p.add_argument("--classes", nargs="+", default=["person"], metavar="CLASS",
                       help="classes whose pairs count as contacts (default: person)")
        p.add_argument("--no-clean", action="store_true", help="skip trajectory cleaning (stitch/split/drop)")

    ana = sub.add_parser("analytics", help="occupancy grid, 2 m proximity and a GeoPackage from any table of ground "
                                           "positions (t_s, track_id, class, x, y)")
    ana.add_argument("positions", metavar="POSITIONS", help="Parquet or CSV with t_s, track_id, class, x, y (metres)")
    ana.add_argument("--camera", required=True, help="camera id (names the output; located via the manifest)")
    ana.add_argument("--out", type=Path, required=True, help="output folder")
    ana.add_argument("--crs", default="EPSG:27700", help="CRS of x, y (default EPSG:27700); output is EPSG:27700")
    ana.add_argument("--start", default=None, help="UTC time that t_s counts from (ISO; default: the Unix epoch)")
    ana.add_argument("--area", default=None, help="visible-area polygon file (GeoJSON/GPKG); default: the hull of "
                                                  "the positions")
    ana.add_argument("--manifest", type=Path, default=Path("data_manifest.yaml"))
    analytics_options(ana)
    ana.set_defaults(func=cmd_analytics)

    rep = sub.add_parser("report", help="a day's city-scale exposure report: GeoPackages, map, CSV and HTML")
    rep.add_argument("--manifest", type=Path, required=True)
    rep.add_argument("--date", required=True, help="YYYY-MM-DD (UTC)")
    rep.add_argument("--out", type=Path, required=True, help="report folder (a <date>/ subfolder is written)")
    rep.add_argument("--runs", type=Path, default=None, help="where `topview run` wrote (default: the manifest's "
                                                             "outputs.root)")
    analytics_options(rep)
    rep.set_defaults(func=cmd_report)

    nig = sub.add_parser("nightly", help="a day of archived clips end to end: pipeline per clip (process pool or "
                                         "Ray), GeoPackages and the city report; resumable")
    nig.add_argument("--manifest", type=Path, required=True)
    nig.add_argument("--date", required=True, help="YYYY-MM-DD (UTC): clips whose name or folder has this date")
    nig.add_argument("--out", type=Path, required=True, help="output root: runs/, report/, ledger/")
    nig.add_argument("--engine", choices=["local", "ray"], default="local")
    nig.add_argument("--workers", type=int, default=2, help="parallel clips (default 2)")
    nig.add_argument("--ray-address", default=None, help="an existing Ray cluster (default: start a local one)")
    nig.add_argument("--max-frames", type=int, default=None, help="frames per clip (default: all)")
    nig.add_argument("--no-rerun", action="store_true", help="no .rrd recordings")
    nig.add_argument("--no-frames", action="store_true", help="recordings without the video")
    nig.add_argument("--blur-people", action="store_true", help="blur people in the recordings' video")
    nig.add_argument("-q", "--quiet", action="store_true")
    nig.add_argument("--dry-run", action="store_true",
                     help="run nothing: per camera, the day's clips that would run or are done already, how its "
                          "road users would be placed on the map and which camera model its clips get")
    nig.add_argument("--json", action="store_true", help="with --dry-run: the plan as JSON")
    nig.set_defaults(func=cmd_nightly)

    arc = sub.add_parser("archive", help="fetch each camera's current JamCam clip and TfL's metadata into the "
                                         "archive layout (retries, timeouts, checksums)")
    arc.add_argument("--cameras", nargs="+", metavar="ID", help="camera ids, e.g. 00001.03601")
    arc.add_argument("--all", action="store_true", help="every camera in TfL's metadata")
    arc.add_argument("--out", type=Path, required=True, help="archive root: <date>/<camera>/<time>_<camera>.mp4")
    arc.add_argument("--stills", action="store_true",
                     help="also each camera's current JamCam image, into <date>/<camera>/stills/ (several stills of "
                          "one view calibrate a camera together: topview camera STILL --pool STILL2 ...)")
    arc.add_argument("--manifest", type=Path, default=Path("data_manifest.yaml"),
                     help="the tfl: section holds the endpoints, timeout and retries")
    arc.set_defaults(func=cmd_archive)

    cal = sub.add_parser("calibrate", help="the paper's manual tool: set z (depth stretch), x (lateral shift) and the "
                                           "heading, preview the grid and the BEV, save them into the manifest")
    cal.add_argument("camera", metavar="CAMERA", help="camera id, e.g. 00001.03601")
    cal.add_argument("--manifest", type=Path, required=True)
    cal.add_argument("--clip", default=None, help="default: the camera's first clip in the manifest's archive")
    cal.add_argument("--z", type=float, default=None, help="paper mode: depth stretch (> 0)")
    cal.add_argument("--x", type=float, default=None, help="paper mode: lateral shift")
    cal.add_argument("--heading", type=float, default=None, help="view direction, degrees clockwise from north")
    cal.add_argument("--max-frames", type=int, default=None, help="frames tracked for the preview (default: all; "
                     "the VP needs the trajectories of a whole clip)")
    cal.add_argument("--preview", type=Path, default=None, help="write the side-by-side preview PNG here")
    cal.add_argument("--save", action="store_true", help="write z, x and heading into the camera's manifest entry")
    cal.set_defaults(func=cmd_calibrate)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO, format="%(levelname)s %(message)s")
    logging.getLogger("pyogrio").setLevel(logging.WARNING)  # one INFO line per layer written otherwise
    return args.func(args)
