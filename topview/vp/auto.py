"""``auto``: combine the CNN, line, motion and track evidence, preferring agreement.

The motion of features on the vehicles (:mod:`topview.vp.motion`) confirms the lines' road VP where it agrees with
it (the lines are the more precise). Otherwise the box trajectories say which line VP is the road's, and the lines
pin it down; the CNN is the fallback for frames with neither.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from topview.vp.lines import estimate_lines, ground_candidates, with_road_vp
from topview.vp.tracks import estimate_tracks
from topview.vp.types import SceneGeometry, is_far_vp, normalise_line, ray_angle_deg  # noqa: F401 (re-exported)

AGREE_DEG = 10.0  # tracks pick the VP family, lines pin it down; detector tracks are off by several degrees
#: a line VP this close to the motion VP is the same direction, found more precisely; a farther one is another
#: family. The motion VP is 0.4 deg off in the median on the synthetic clips (flat-shaded vehicles, a handful in
#: 4 s) but up to 3-6 deg, where the lines are within 0.4; and 1.5 deg off the annotated traffic of JamCam 07355
MOTION_AGREE_DEG = 5.0
MIN_MOTION_CONFIDENCE = 0.2
#: the trajectories' VP counts as a hint among the line VPs from this confidence
MIN_TRACK_CONFIDENCE = 0.15


def _through(horizon: np.ndarray, point: np.ndarray) -> np.ndarray:
    """The horizon's direction, moved to pass through ``point`` (the road VP lies on the horizon)."""
    a, b, _ = horizon
    return normalise_line([a, b, -(a * point[0] + b * point[1])])


def _on_horizon(vp: np.ndarray, horizon: np.ndarray, w: int, h: int) -> tuple[np.ndarray, np.ndarray]:
    """The road VP ``vp`` (from other evidence) with the lines' ``horizon``: the horizon moved through a near VP;
    a far VP (traffic across the view) fixes a direction, not a height, so it is put on the horizon instead.
    Moving the horizon through a far VP swings it by the VP's small angular error times its distance: seen, a
    50-frame clip whose turning car chose a VP 47,000 px away put the horizon below the image, and JamCam 07450's
    night clip, whose trajectories (YOLOX on a 416x352 input) put the VP 54,000 px to the left, a horizon 2,400
    px above it (a tilt of 83 deg, where the lines' horizon gives 6)."""
    if not is_far_vp(vp, w, h):
        return vp, _through(horizon, vp)
    a, b, c = horizon
    return vp - (a * vp[0] + b * vp[1] + c) * np.array([a, b]), horizon


def _track_vote(candidates, tracks: pd.DataFrame, frame_size: tuple[int, int],
                threshold_deg: float = 5.0) -> tuple[int | None, float]:
    """The line VP the vehicle trajectories agree with most: (index, share of the trajectories supporting it).

    One vote per trajectory; a tie goes to the candidate with the most line support (the lines find them in that
    order): two candidates a few degrees apart both take the votes of the trajectories between them.
    Weighting the votes by pixel travel let one bus crossing near the camera outvote the cars driving along the
    road (synthetic seed 507: the cross VP had 71% of the travel and half of the tracks; its median BEV error
    fell from 1.34 to 0.70 m with one vote per track)."""
    from topview.vp.lines import angular_residual
    from topview.vp.tracks import trajectory_segments

    seg = trajectory_segments(tracks, frame_size=frame_size)
    if len(seg) < 2 or not candidates:
        return None, 0.0
    vps = np.array([[v[0], v[1], 1.0] for v in candidates])
    agree = angular_residual(seg, vps) < np.radians(threshold_deg)  # (candidate, trajectory)
    share = agree.mean(1)
    best = int(share.argmax())
    return best, float(share[best])


def _with_motion(from_lines: SceneGeometry, from_motion: SceneGeometry, w: int, h: int) -> SceneGeometry | None:
    """The lines' road VP where the motion VP agrees with it (the lines are the more precise), the motion VP
    itself where there are no lines, else None: the motion alone does not set the road VP where the lines
    disagree with it, and the box trajectories vote among the line VPs as before.

    Why not: on JamCam 03601 (Blackfriars Rd, rising to the bridge) the features' VP is the near road's
    direction, 40-60 px below where the far traffic is still seen; a level horizon through it put a bus 294 m
    away at 69 m/s."""
    evidence = {"lines": from_lines.as_json(), "motion": from_motion.as_json()}
    if from_lines.confidence <= 0:
        evidence["lines_result"] = from_lines
        return SceneGeometry(from_motion.vp, from_motion.horizon, "auto", float(from_motion.confidence * 0.9),
                             evidence)
    # only the lines' own road VP: letting the motion pick another line VP went wrong on synthetic seed 502, where
    # a motion VP 5 deg off the truth lay 1.6 deg from a line VP 3.6 deg off it (the lines' own: 0.2 deg)
    gap = ray_angle_deg(from_lines.vp, from_motion.vp, w, h)
    if gap > MOTION_AGREE_DEG:
        return None
    evidence["lines_vs_motion_deg"] = float(gap)
    evidence["lines_result"] = from_lines
    conf = 1 - (1 - from_lines.confidence) * (1 - from_motion.confidence) + 0.2  # as when the tracks agree
    return SceneGeometry(from_lines.vp, from_lines.horizon, "auto", float(np.clip(conf, 0, 1)), evidence)


def estimate_auto(image_bgr: np.ndarray, tracks: pd.DataFrame | None = None, cnn=None,
                  mask: np.ndarray | None = None, looks_down: bool = True, lens=None,
                  motion: pd.DataFrame | None = None) -> SceneGeometry:
    """``cnn`` is a CnnVP or a callable returning one; it is only run when tracks give no VP (it is the weakest
    evidence and the slowest to load). ``looks_down``: see :func:`~topview.vp.lines.estimate_lines`.
    ``lens``: a distorted view's lens; ``tracks`` and ``motion`` are then on its undistorted canvas, and so is
    the result (the CNN, trained on pinhole views, is not asked). ``motion``: the clip's feature tracks
    (:meth:`topview.vp.motion.FeatureTracer.points`): where their VP agrees with the lines', it confirms it
    (before the box tracks are asked); with no line evidence it stands alone."""
    h, w = image_bgr.shape[:2] if lens is None else lens.canvas_size[::-1]
    from_lines = estimate_lines(image_bgr, mask=mask, looks_down=looks_down, lens=lens)
    from_motion = None
    if motion is not None and len(motion):
        from topview.vp.motion import motion_vp

        from_motion = motion_vp(motion, w, h, tracks)
        chosen = _with_motion(from_lines, from_motion, w, h) if from_motion.confidence >= MIN_MOTION_CONFIDENCE \
            else None
        if chosen is not None:
            return chosen
    from_tracks = estimate_tracks(tracks, w, h) if tracks is not None and len(tracks) else None
    from_cnn = None
    hint = None
    if from_tracks is not None and from_tracks.confidence > MIN_TRACK_CONFIDENCE:
        hint = from_tracks.vp
    elif cnn is not None and lens is None and from_lines.confidence < 0.3:
        # the CNN is coarse on real footage (see pipelines/evaluate_vp.py): it only steers weak line evidence
        model = cnn() if isinstance(cnn, type) or not hasattr(cnn, "estimate") else cnn
        from_cnn = model.estimate(image_bgr)
        hint = from_cnn.vp if from_cnn.confidence > 0 else None
    if hint is not None:
        from_lines = with_road_vp(from_lines, hint, w, h)
    evidence = {"lines": from_lines.as_json(), "lines_result": from_lines}
    if from_tracks is not None:
        evidence["tracks"] = from_tracks.as_json()
    if from_cnn is not None:
        evidence["cnn"] = from_cnn.as_json()
    if from_motion is not None:  # asked, but it did not agree with the lines (or was unsure)
        evidence["motion"] = from_motion.as_json()
    if from_tracks is not None and from_lines.confidence > 0:
        # the traffic votes among the line VPs: lines are precise, trajectories say which one is the road
        candidates = [from_lines.extra["vps"][i] for i in ground_candidates(from_lines)]
        if looks_down:
            # a camera looking down has its horizon above the principal point: a candidate whose horizon (the
            # lines' direction through it) passes below the centre is not a ground direction
            a, b, _ = from_lines.horizon
            candidates = [v for v in candidates if a * (v[0] - w / 2) + b * (v[1] - h / 2) < 0]
        best, share = _track_vote(candidates, tracks, (w, h))
        evidence["track_vote_share"] = share
        if best is not None and share >= 0.4:
            conf = float(np.clip(0.5 * from_lines.confidence + 0.5 * share, 0, 1))
            vp, horizon = _on_horizon(np.asarray(candidates[best], float), from_lines.horizon, w, h)
            return SceneGeometry(vp, horizon, "auto", conf, evidence)
    if hint is not None and from_lines.confidence > 0:
        gap = ray_angle_deg(from_lines.vp, hint, w, h)
        evidence["lines_vs_hint_deg"] = gap
        if gap <= AGREE_DEG:
            lines_conf = from_lines.confidence
            if from_tracks is not None and hint is from_tracks.vp:
                conf = 1 - (1 - lines_conf) * (1 - from_tracks.confidence) + 0.2
            else:
                # the CNN is coarse (degrees) and says 0.4 of any textured frame: within 10 deg of it a weak line
                # VP can fall by chance (blurred noise: 0.05 from lines became 0.63), so its agreement counts in
                # proportion to the lines' own confidence
                conf = lines_conf + (1 - lines_conf) * from_cnn.confidence * lines_conf
            return SceneGeometry(from_lines.vp, from_lines.horizon, "auto", float(np.clip(conf, 0, 1)), evidence)
        if from_tracks is not None and hint is from_tracks.vp:
            # lines disagree with the traffic: trust the traffic, keep the lines' horizon tilt
            vp, horizon = _on_horizon(np.asarray(from_tracks.vp, float), from_lines.horizon, w, h)
            return SceneGeometry(vp, horizon, "auto", from_tracks.confidence * 0.8, evidence)
    if from_lines.confidence > 0:
        return SceneGeometry(from_lines.vp, from_lines.horizon, "auto", from_lines.confidence * 0.7, evidence)
    if from_cnn is not None:
        return SceneGeometry(from_cnn.vp, from_cnn.horizon, "auto", from_cnn.confidence, evidence)
    return SceneGeometry(from_lines.vp, from_lines.horizon, "auto", 0.0, evidence)


#: a road VP this far (deg, seen from the image's bottom centre) from where the traffic points is another
#: direction's: on the 12 real night clips and the labelled ones the chosen VP is within 10 deg of both
EVIDENCE_DISAGREE_DEG = 30.0


def evidence_disagreement(geometry: SceneGeometry, width: int, height: int) -> str | None:
    """A sentence where ``auto``'s road VP lies more than :data:`EVIDENCE_DISAGREE_DEG` from the trajectories' VP or
    the motion VP it was given (each where confident enough to count), else None. Seen on the first 20 frames of
    JamCam 03601: no trajectory to vote yet, the lines' strongest VP was the cross street's, 33,600 px to the left
    (a road yaw of -88 deg), 102 deg from where the features on the cars moved."""
    for key, label, floor in (("tracks", "the vehicles' trajectories", MIN_TRACK_CONFIDENCE),
                              ("motion", "the features on the vehicles", MIN_MOTION_CONFIDENCE)):
        said = geometry.extra.get(key)
        if not isinstance(said, dict) or said.get("confidence", 0.0) < floor:
            continue
        gap = ray_angle_deg(np.asarray(said["vp"], float), geometry.vp, width, height)
        if gap > EVIDENCE_DISAGREE_DEG:
            vp, other = np.round(geometry.vp).astype(int).tolist(), np.round(said["vp"]).astype(int).tolist()
            return (f"the road VP {vp} is {gap:.0f} deg from where {label} point ({other}): the road's direction "
                    "may be another road's (too little traffic to vote among the lines' directions), so this "
                    "clip's BEV, speeds and heading are suspect; a longer clip, pooling the camera's clips "
                    "(topview camera --pool) or a survey fixes it")
    return None
