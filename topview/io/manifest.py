"""``data_manifest.yaml``: cameras, clip archive, models, detector/tracker settings, outputs, analytics.

Validated by pydantic; every error names the file, the key (``cameras[2].lat``) and what is wrong.
"""

from __future__ import annotations

import glob as globlib
import logging
import re
from datetime import date
from functools import lru_cache
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, PrivateAttr, ValidationError, field_validator, model_validator

from topview.camera.standards import ROAD_STANDARDS
from topview.io.video import CAMERA_ID_RE, camera_id_from_name, start_time_from_name

CAMERA_ID_PATTERN = r"^\d{5}\.\d{5}$"
log = logging.getLogger(__name__)


class ManifestError(ValueError):
    """A manifest that cannot be used; the message says which file, which key and why."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


LANE_WIDTH_RANGE_M = (2.0, 5.0)  # narrow urban lanes to wide bus lanes; outside it, a wrong unit
#: the fields of a metric camera saved by `topview camera ... --save`
SAVED_CAMERA_FIELDS = ("focal_px", "camera_height_m", "tilt_deg", "roll_deg", "road_yaw_deg", "image_size",
                       "pooled_clips", "pooled_stills", "confidence", "scale_rel_error", "focal_rel_error",
                       "view_signature", "lens_k")


class CalibrationOverride(_Strict):
    """Per-camera calibration values set by hand (the paper's z / x values) or surveyed (homography)."""

    mode: Literal["metric", "paper", "explicit"] | None = None
    z: float | None = Field(None, gt=0, description="paper mode: depth stretch")
    x: float | None = Field(None, description="paper mode: lateral shift")
    homography: list[list[float]] | None = Field(None, description="3x3 image -> ground (metres)")
    image_points: list[tuple[float, float]] | None = None
    ground_points: list[tuple[float, float]] | None = None
    ground_crs: str | None = Field(None, description="explicit mode: the CRS of ground_points (or of the "
                                   "homography's ground), e.g. EPSG:27700, or EPSG:4326 for lon/lat clicked on a "
                                   "web map; the survey then places the camera and its road users on the map "
                                   "itself (no lat/lon or heading needed). Unset: metres in a local frame of the "
                                   "surveyor's choosing, placed on the map by the camera's lat/lon and heading_deg")
    road_bearing_deg: float | None = Field(None, ge=0, lt=360, description="the road's compass bearing the way the "
                                           "camera looks along it (toward where its lines meet); the camera's "
                                           "heading is this turned by the road's measured direction in each clip")
    road_bearing_of: Literal["view", "traffic"] = Field(
        "view", description="'view' (default): road_bearing_deg is the way the camera looks along the road. "
                            "'traffic', on a one-way road only: the traffic's bearing, so the way the camera looks is "
                            "read from whether each clip's vehicles go away from it or come toward it "
                            "(topview.geo.heading)")
    lane_width_m: float | None = Field(None, ge=LANE_WIDTH_RANGE_M[0], le=LANE_WIDTH_RANGE_M[1],
                                       description="metric mode: width of the painted lanes, the lane markings' "
                                                   "size prior (default 3.5 m); UK trunk roads have 3.65 m, urban "
                                                   "lanes are often narrower")
    # a metric camera saved by `topview camera CLIP --pool ... --save` (pooled over several clips of the camera)
    focal_px: float | None = Field(None, gt=0, description="metric mode: focal length in pixels")
    camera_height_m: float | None = Field(None, gt=0, le=200, description="metric mode: height above the road")
    tilt_deg: float | None = Field(None, gt=-90, lt=90, description="metric mode: downward tilt")
    roll_deg: float | None = Field(None, ge=-45, le=45)
    road_yaw_deg: float | None = Field(None, ge=-180, le=180, description="road direction relative to the view")
    image_size: tuple[int, int] | None = Field(None, description="metric mode: width, height the camera was "
                                                                 "estimated at")
    pooled_clips: int | None = Field(None, ge=1, description="clips the saved camera was pooled over")
    pooled_stills: int | None = Field(None, ge=1, description="stills of one view the saved camera was pooled over")
    confidence: float | None = Field(None, ge=0, le=1, description="the saved camera's confidence when estimated")
    scale_rel_error: float | None = Field(None, ge=0, description="the saved camera's stated relative error of "
                                          "its scale when estimated (calibration.json's scale_rel_error)")
    focal_rel_error: float | None = Field(None, ge=0, description="the saved camera's stated relative error of "
                                          "its focal length when estimated (calibration.json's focal_rel_error)")
    view_signature: str | None = Field(None, description="the view the saved camera belongs to (.npy, relative "
                                                         "to the manifest); clips of another view calibrate alone")
    lens_k: float | None = Field(None, ge=-1.5, le=0.5, description="metric mode: the saved camera's lens "
                                 "distortion (division model, half-diagonal units; < 0 barrel), see "
                                 "topview/camera/lens.py; the camera's values are on its undistorted canvas")

    @model_validator(mode="after")
    def _check_pairs(self) -> "CalibrationOverride":
        if self.homography is not None and (len(self.homography) != 3 or any(len(r) != 3 for r in self.homography)):
            raise ValueError("homography must be a 3x3 list of lists")
        if (self.image_points is None) != (self.ground_points is None):
            raise ValueError("image_points and ground_points must be given together")
        if self.ground_crs is not None:
            if self.image_points is None and self.homography is None:
                raise ValueError("ground_crs is the CRS of ground_points or of the homography's ground: give them")
            from topview.geo.transform import checked_crs, crs_to_lonlat, off_the_grid

            checked_crs(self.ground_crs)
            if self.ground_points is not None:
                lon, lat = crs_to_lonlat([p[0] for p in self.ground_points], [p[1] for p in self.ground_points],
                                         self.ground_crs)
                for i, (x, y) in enumerate(zip(lon, lat)):  # a survey's handful of points
                    if problem := off_the_grid(float(x), float(y)):
                        raise ValueError(f"ground_points[{i}] in {self.ground_crs}: {problem}")
        if self.image_points is not None:
            if len(self.image_points) != len(self.ground_points):
                raise ValueError(f"{len(self.image_points)} image_points but {len(self.ground_points)} ground_points")
            if len(self.image_points) < 4:
                raise ValueError(f"need at least 4 image/ground point pairs, got {len(self.image_points)}")
        camera = [self.focal_px, self.camera_height_m, self.tilt_deg, self.roll_deg, self.image_size]
        if any(v is not None for v in camera) and any(v is None for v in camera):
            raise ValueError("a saved metric camera needs focal_px, camera_height_m, tilt_deg, roll_deg and "
                             "image_size together")
        return self

    @property
    def has_metric_camera(self) -> bool:
        return self.focal_px is not None

    def pooled_over(self) -> str | None:
        """What the saved camera was pooled over ("3 clips", "4 stills"), or None where that is not recorded."""
        if self.pooled_stills:
            return f"pooled over {self.pooled_stills} still{'s' * (self.pooled_stills > 1)}"
        if self.pooled_clips:
            return f"pooled over {self.pooled_clips} clip{'s' * (self.pooled_clips > 1)}"
        return None

    def without_saved_camera(self) -> "CalibrationOverride":
        """The same override with the saved metric camera left out (the clip is calibrated afresh)."""
        return self.model_copy(update=dict.fromkeys(SAVED_CAMERA_FIELDS))


class Camera(_Strict):
    """A camera. A manifest entry may leave out what TfL's metadata already has (name, lat, lon, view): its own
    keys win over TfL's, the rest comes from there. A camera with no coordinates anywhere still runs (BEV metres,
    its calibration), with no map positions."""

    id: str = Field(pattern=CAMERA_ID_PATTERN, description="TfL JamCam id such as 00001.03601")
    name: str = ""
    lat: float | None = Field(None, ge=-90, le=90)
    lon: float | None = Field(None, ge=-180, le=180)
    view: str = ""
    heading_deg: float | None = Field(None, ge=0, lt=360, description="view direction, clockwise from north")
    calibration: CalibrationOverride | None = None

    @model_validator(mode="after")
    def _both_coordinates(self) -> "Camera":
        if (self.lat is None) != (self.lon is None):
            raise ValueError("give lat and lon together (or neither, to take TfL's)")
        if self.has_position:
            from topview.geo.transform import off_the_grid

            problem = off_the_grid(self.lon, self.lat)
            if problem:
                raise ValueError(problem)
        return self

    @property
    def has_position(self) -> bool:
        return self.lat is not None and self.lon is not None

    @property
    def lonlat(self) -> tuple[float, float] | None:
        """(lon, lat) where the camera has a position, else None."""
        return (self.lon, self.lat) if self.has_position else None


class CameraMetadata(_Strict):
    """TfL's camera dumps, merged into the camera table (manifest entries win)."""

    tfl_csv: Path | None = None
    tfl_geojson: Path | None = None


_NAMING_FIELDS = {"{date}": r"(?P<date>\d{4}-\d{2}-\d{2})", "{camera_id}": r"(?P<camera_id>\d{5}\.\d{5})"}


@lru_cache(maxsize=16)
def naming_regex(naming: str) -> re.Pattern:
    """The regex of a clip layout such as ``{date}/{camera_id}/*.mp4``: ``{date}`` (YYYY-MM-DD) and
    ``{camera_id}`` (TfL's 00001.03601) are captured, ``*`` matches within one folder name, ``**`` across them."""
    out = ""
    for part in re.split(r"(\{[a-z_]+\}|\*\*/|\*\*|\*)", naming):
        if part in _NAMING_FIELDS:
            out += _NAMING_FIELDS[part]
        elif part.startswith("{"):
            raise ValueError(f"unknown field {part} in naming {naming!r}; use {{date}} and {{camera_id}}")
        elif part == "**/":
            out += r"(?:[^/]+/)*"
        elif part == "**":
            out += r".*"
        elif part == "*":
            out += r"[^/]*"
        else:
            out += re.escape(part)
    return re.compile(out + r"$")


class Clips(_Strict):
    archive_root: Path | None = None
    glob: str = "**/*.mp4"
    files: list[Path] = Field(default_factory=list)
    naming: str = Field("{date}/{camera_id}/*.mp4",
                        description="the layout under archive_root that gives a clip's day and camera when its "
                                    "file name does not carry them")

    @field_validator("naming")
    @classmethod
    def _known_fields(cls, naming: str) -> str:
        naming_regex(naming)
        return naming

    @model_validator(mode="after")
    def _one_source(self) -> "Clips":
        if self.archive_root is None and not self.files:
            raise ValueError("give either archive_root (with glob) or an explicit list of files")
        return self


class ModelFile(_Strict):
    file: str
    sha256: str | None = Field(None, pattern=r"^[0-9a-f]{64}$")
    url: str | None = None
    kind: Literal["yolox", "ultralytics", "fastestdet", "torch"] = "yolox"


class DetectorSettings(_Strict):
    model: str = "yolox_nano"
    score_threshold: float = Field(0.1, ge=0, le=1)
    nms_iou: float = Field(0.45, gt=0, le=1)
    batch_size: int = Field(8, ge=1, le=256)
    input_size: int | None = Field(None, ge=32, multiple_of=32,
                                   description="run a YOLOX model at this square input instead of its exported size")
    fit_input: bool = Field(False, description="run YOLOX on only the rows (columns) of its input a frame fills, "
                            "plus 64 px of letterbox grey: a 1080p frame at 960 in 0.65x the time, the same boxes, "
                            "scores about 1.5% apart; JamCam's 352x288 keeps the whole square")
    frame_stride: int = Field(1, ge=1, le=10, description="detect every Nth frame; the tracker interpolates the "
                                                         "frames between (3: a third of the detection time)")


class TrackerSettings(_Strict):
    name: Literal["bytetrack", "deepsort"] = "bytetrack"
    high_score: float = Field(0.3, ge=0, le=1)
    low_score: float = Field(0.05, ge=0, le=1)
    new_track_score: float = Field(0.4, ge=0, le=1)
    match_iou: float = Field(0.2, gt=0, le=1)
    max_age_frames: int = Field(60, ge=1)
    interpolate_gap_frames: int = Field(40, ge=0)
    min_hits: int | None = Field(None, ge=1, description="matches to confirm a track (tracker default if unset)")
    class_score_scale: dict[str, float] | None = Field(
        None, description="ByteTrack: class -> factor its boxes' scores are divided by before the thresholds, "
                          "e.g. {person: 0.5}")
    seed_inside_max: dict[str, float] | None = Field(
        None, description="ByteTrack: class -> the share of a new box's (or of the track's, the smaller) area inside "
                          "a track of its class matched in the same frame above which it starts no track (unset: "
                          "{person: 0.6}, topview.track.bytetrack.SEED_INSIDE_MAX; {}: off)")
    extend_tracks: bool | None = Field(
        None, description="ByteTrack: follow each track back before the box that started it and on after it was "
                          "lost, through the low-score boxes no track took (offline: the clip is whole; "
                          "topview.track.extend; unset: off)")

    @field_validator("class_score_scale", "seed_inside_max")
    @classmethod
    def _known_classes(cls, value):
        from topview.classes import class_factors

        class_factors(value)  # raises naming the class
        return value


class Outputs(_Strict):
    root: Path = Path("out")
    rerun: bool = True
    log_frames: bool = True


class Analytics(_Strict):
    grid_cell_m: float = Field(1.0, gt=0)
    proximity_threshold_m: float = Field(2.0, gt=0)
    min_event_s: float = Field(0.2, ge=0)  # the shortest contact event counted (shorter ones are flicker)


RoadUserClass = Literal["person", "bicycle", "car", "motorcycle", "bus", "truck"]


class Geometry(_Strict):
    """Sizes the metric camera and the 3D boxes assume."""

    class_sizes_m: dict[RoadUserClass, tuple[float, float, float]] = Field(
        default_factory=dict, description="length, width, height (m) per class over the defaults (car 4.5 x 1.8 "
                                          "x 1.5): a fleet's own means, e.g. KITTI's cars 3.88 x 1.63 x 1.53")
    lane_dashes_m: list[tuple[float, float]] = Field(
        default_factory=list, description="the road's broken-line standards as (line, gap) in metres, e.g. "
                                          "[[3, 6], [6, 12], [1.5, 1.5]] on Czech roads: their period scales "
                                          "the camera along the road (topview.camera.dashes); none by default, "
                                          "as countries differ")
    road_standards: str | None = Field(
        None, description="the country whose road-marking standards the roads follow (topview.camera.standards: "
                          "GB, CZ): its broken lines where lane_dashes_m is not given, its lane width where "
                          "lane_width_m is not")
    lane_width_m: float | None = Field(None, ge=LANE_WIDTH_RANGE_M[0], le=LANE_WIDTH_RANGE_M[1],
                                       description="the roads' lane width (a camera's calibration.lane_width_m "
                                                   "wins); default: road_standards' width, else 3.5 m")
    motion_vp: bool = Field(True, description="follow corner features on the detected vehicles while tracking "
                                              "(optical flow), for the road VP (topview.vp.motion); costs about "
                                              "1.3 ms a 352x288 frame")

    @field_validator("road_standards")
    @classmethod
    def _known_standards(cls, code: str | None) -> str | None:
        if code is not None and code.upper() not in ROAD_STANDARDS:
            raise ValueError(f"{code!r}: no road-marking standards known for it; known: "
                             f"{', '.join(sorted(ROAD_STANDARDS))} (or give lane_dashes_m and lane_width_m "
                             "yourself)")
        return None if code is None else code.upper()

    @model_validator(mode="after")
    def _standards_fill_in(self) -> "Geometry":
        """The named country's sizes where the manifest gives none of its own (an explicit empty
        ``lane_dashes_m`` stays empty)."""
        if self.road_standards is not None:
            standards = ROAD_STANDARDS[self.road_standards]
            if "lane_dashes_m" not in self.model_fields_set:
                self.lane_dashes_m = list(standards.dashes_m)
            if self.lane_width_m is None:
                self.lane_width_m = standards.lane_width_m
        return self

    @field_validator("class_sizes_m")
    @classmethod
    def _plausible(cls, sizes: dict) -> dict:
        for name, dims in sizes.items():
            if not all(0.1 <= d <= 25 for d in dims):
                raise ValueError(f"{name}: {list(dims)} m; each of length, width, height must be 0.1-25 m "
                                 "(metres, not feet or centimetres)")
        return sizes

    @field_validator("lane_dashes_m")
    @classmethod
    def _plausible_dashes(cls, patterns: list) -> list:
        for line, gap in patterns:
            if not (0.3 <= line <= 30 and 0.3 <= gap <= 60):
                raise ValueError(f"[{line:g}, {gap:g}]: a dash is 0.3-30 m long and its gap 0.3-60 m "
                                 "(metres, not feet or centimetres)")
        return patterns


class Dataset(_Strict):
    """A VP training set. ``kind``: ``synthetic`` (rendered by topview.synth; ``images`` frames), ``clips``
    (real clips under ``path``, labelled by the geometric estimators; ``frames_per_clip`` from each), or
    ``external`` (a published set, e.g. the paper's, used only where ``available``)."""

    name: str
    source: str
    kind: Literal["synthetic", "clips", "external"] = "external"
    images: int | None = None
    frames_per_clip: int | None = Field(None, gt=0)
    split: str | None = None
    available: bool = False
    path: Path | None = None


class TflEndpoints(_Strict):
    """Where ``topview archive`` fetches the current JamCam clips and camera metadata (TfL's public endpoints)."""

    metadata_url: str = "https://api.tfl.gov.uk/Place/Type/JamCam"
    video_url: str = Field("https://s3-eu-west-1.amazonaws.com/jamcams.tfl.gov.uk/{camera_id}.mp4",
                           description="used when the metadata gives no videoUrl for a camera")
    image_url: str = Field("https://s3-eu-west-1.amazonaws.com/jamcams.tfl.gov.uk/{camera_id}.jpg",
                           description="used by `topview archive --stills` when the metadata gives no imageUrl")
    timeout_s: float = Field(20.0, gt=0)
    retries: int = Field(3, ge=0)
    backoff_s: float = Field(1.0, ge=0)


class Manifest(_Strict):
    cameras: list[Camera] = Field(default_factory=list)
    camera_metadata: CameraMetadata | None = None
    clips: Clips | None = None
    models: dict[str, ModelFile] = Field(default_factory=dict)
    detector: DetectorSettings = Field(default_factory=DetectorSettings)
    tracker: TrackerSettings = Field(default_factory=TrackerSettings)
    outputs: Outputs = Field(default_factory=Outputs)
    analytics: Analytics = Field(default_factory=Analytics)
    geometry: Geometry = Field(default_factory=Geometry)
    datasets: list[Dataset] = Field(default_factory=list)
    tfl: TflEndpoints = Field(default_factory=TflEndpoints)

    #: where the file was read from (relative paths inside it resolve against its folder)
    source: Path | None = Field(None, exclude=True)
    #: camera entries left out because they did not validate (``parse_manifest(..., skip_bad_cameras=True)``):
    #: (camera id, or None where the id itself is unreadable; what was wrong, naming the entry)
    camera_problems: list[tuple[str | None, str]] = Field(default_factory=list, exclude=True)
    _camera_table: dict[str, Camera] | None = PrivateAttr(None)

    @model_validator(mode="after")
    def _stride_is_interpolated(self) -> "Manifest":
        gap = self.tracker.interpolate_gap_frames
        if self.detector.frame_stride > 1 and gap < self.detector.frame_stride - 1:
            raise ValueError(f"detector.frame_stride {self.detector.frame_stride} leaves "
                             f"{self.detector.frame_stride - 1} frames between detections, more than "
                             f"tracker.interpolate_gap_frames ({gap}) fills")
        return self

    @field_validator("cameras")
    @classmethod
    def _unique_ids(cls, cameras: list[Camera]) -> list[Camera]:
        seen: set[str] = set()
        for cam in cameras:
            if cam.id in seen:
                raise ValueError(f"camera id {cam.id} is listed twice")
            seen.add(cam.id)
        return cameras

    def resolve(self, path: Path | str) -> Path:
        """A path from the manifest, relative to the manifest's own folder."""
        path = Path(path).expanduser()
        if path.is_absolute() or self.source is None:
            return path
        return (self.source.parent / path).resolve()

    def camera_table(self) -> dict[str, Camera]:
        """All known cameras: TfL metadata first, then the manifest's own entries on top (read once)."""
        if self._camera_table is None:
            self._camera_table = self._load_camera_table()
        return self._camera_table

    def _load_camera_table(self) -> dict[str, Camera]:
        from topview.io.tfl_cameras import load_tfl_cameras

        table: dict[str, Camera] = {}
        if self.camera_metadata is not None:
            found = {}
            for key in ("tfl_csv", "tfl_geojson"):
                value = getattr(self.camera_metadata, key)
                if value is None:
                    continue
                path = self.resolve(value)
                if path.is_file():
                    found[key.replace("tfl_", "") + "_path"] = path
                else:
                    log.warning("%s: camera_metadata.%s: %s does not exist; TfL cameras from it are unknown",
                                self.source or "<manifest>", key, path)
            table.update(load_tfl_cameras(**found))
        for i, cam in enumerate(self.cameras):
            tfl = table.get(cam.id)
            # the entry's own keys over TfL's (a heading or a calibration added to a TfL camera)
            table[cam.id] = (Camera.model_validate(tfl.model_dump() | cam.model_dump(exclude_unset=True)) if tfl
                             else cam)
            surveyed_on_map = cam.calibration is not None and cam.calibration.ground_crs is not None
            if not table[cam.id].has_position and not surveyed_on_map:
                log.warning("%s: cameras[%d] (%s) has no lat/lon, here or in TfL's metadata: its clips get BEV "
                            "metres, no map positions", self.source or "<manifest>", i, cam.id)
        return table

    def _from_layout(self, clip: Path | str) -> dict[str, str]:
        """``{date}`` and ``{camera_id}`` of a clip under ``clips.archive_root``, read through ``clips.naming``."""
        if self.clips is None or self.clips.archive_root is None:
            return {}
        root = self.resolve(self.clips.archive_root).resolve()
        try:
            rel = Path(clip).resolve().relative_to(root).as_posix()
        except ValueError:  # not under the archive
            return {}
        match = naming_regex(self.clips.naming).match(rel)
        return {k: v for k, v in match.groupdict().items() if v} if match else {}

    def clip_camera_id(self, clip: Path | str) -> str | None:
        """The clip's camera: from its file name (``..._00001.03601.mp4``), else from the archive layout."""
        return camera_id_from_name(clip) or self._from_layout(clip).get("camera_id")

    def clip_day(self, clip: Path | str) -> date | None:
        """The clip's day: from the start time in its file name, else the layout's ``{date}`` folder."""
        start = start_time_from_name(clip)
        if start is not None:
            return start.date()
        day = self._from_layout(clip).get("date")
        return date.fromisoformat(day) if day else None

    def clip_paths(self) -> list[Path]:
        """Every clip the manifest names, sorted, de-duplicated."""
        if self.clips is None:
            return []
        paths = [self.resolve(p) for p in self.clips.files]
        if self.clips.archive_root is not None:
            root = self.resolve(self.clips.archive_root)
            # a folder the glob matches (``…/clip.mp4/``) is not a clip; a file that is not a video still is one
            paths += [Path(p) for p in globlib.glob(str(root / self.clips.glob), recursive=True)
                      if not Path(p).is_dir()]
        return sorted({p.resolve() for p in paths})


def _format_location(loc: tuple[Any, ...]) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out or "(top level)"


def _problems(err: ValidationError, prefix: tuple = ()) -> list[str]:
    """One line per failed check: where (``cameras[2].lat``), what, and the value given."""
    lines = []
    for e in err.errors():
        given = e.get("input")
        shown = "" if isinstance(given, (dict, list)) else f" (got {given!r})"
        lines.append(f"{_format_location(prefix + tuple(e['loc']))}: {e['msg']}{shown}")
    return lines


def _usable_camera_entries(entries: list) -> tuple[list, list[tuple[str | None, str]]]:
    """The camera entries that validate and name a camera no other entry names, and what is wrong with the rest
    (camera id or None, message): one bad entry among hundreds leaves its camera to TfL's metadata alone, not
    the whole night unrun."""
    ids = [e.get("id") if isinstance(e, dict) else None for e in entries]
    where: dict = {}  # id -> the entries that name it
    for i, cam_id in enumerate(ids):
        if isinstance(cam_id, str):
            where.setdefault(cam_id, []).append(i)
    kept, problems = [], []
    for i, (entry, cam_id) in enumerate(zip(entries, ids)):
        shown = cam_id if isinstance(cam_id, str) and CAMERA_ID_RE.fullmatch(cam_id) else None
        try:
            Camera.model_validate(entry)
        except ValidationError as err:
            problems.append((shown, "; ".join(_problems(err, ("cameras", i)))))
            continue
        twins = [j for j in where.get(cam_id, ()) if j != i]
        if twins:
            problems.append((shown, f"cameras[{i}]: camera id {cam_id} is listed twice (also cameras"
                                    f"{twins}); neither entry is used"))
            continue
        kept.append(entry)
    return kept, problems


def parse_manifest(data: Any, source: Path | str = "<manifest>", skip_bad_cameras: bool = False) -> Manifest:
    """Validate already-loaded YAML data; errors list every bad key.

    ``skip_bad_cameras``: a camera entry that does not validate (or shares its id with another) is left out and
    listed in ``camera_problems`` instead of failing the whole manifest; the batch commands run that way, so
    its camera's clips still run on TfL's metadata and say why."""
    source = Path(source)
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ManifestError(f"{source}: expected a mapping at the top level, got {type(data).__name__}")
    problems: list[tuple[str | None, str]] = []
    if skip_bad_cameras and isinstance(data.get("cameras"), list):
        kept, problems = _usable_camera_entries(data["cameras"])
        data = {**data, "cameras": kept}
    try:
        manifest = Manifest.model_validate(data)
    except ValidationError as err:
        lines = [f"  {line}" for line in _problems(err)]
        raise ManifestError(f"{source}: invalid manifest, {len(lines)} problem(s):\n" + "\n".join(lines)) from None
    manifest.source = source.resolve() if source.exists() else None
    manifest.camera_problems = problems
    return manifest


def load_manifest(path: Path | str, skip_bad_cameras: bool = False) -> Manifest:
    """Read and validate a manifest file (``skip_bad_cameras``: see :func:`parse_manifest`)."""
    path = Path(path)
    if not path.exists():
        raise ManifestError(f"{path}: manifest file does not exist")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise ManifestError(f"{path}: not valid YAML{where}: {getattr(err, 'problem', err)}") from None
    return parse_manifest(data, path, skip_bad_cameras)


__all__ = [
    "CAMERA_ID_RE", "Camera", "CalibrationOverride", "Manifest", "ManifestError", "camera_id_from_name",
    "load_manifest", "parse_manifest",
]
