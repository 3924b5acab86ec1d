"""The city-scale exposure report: CSV tables, a map (PNG) and one HTML page tying them together.

Reads only the analytics' tables; draws with matplotlib's Agg backend (no display, no tiles to download), on the
British National Grid so distances on the map are metres.
"""

from __future__ import annotations

import html
from pathlib import Path

import numpy as np
import pandas as pd

from topview.analytics.counts import OBSERVED_FIELDS
from topview.camera.calibrate import DEFAULT_HFOV_DEG
from topview.outputs.atomic import atomic_path
from topview.outputs.geopackage import ATTRIBUTION
from topview.outputs.tables import write_csv

TOP_N = 15

#: what a reader of the counts must know about the people behind them (measured: ``pipelines/evaluate_people.py``)
PEOPLE_RECALL_NOTE = ("At JamCam's 352 x 288 the detector and tracker find about 4 in 10 of the people a frame "
                      "shows (on 12 real frames whose people were judged by eye, 2026-12-24), and a pair counts only "
                      "when both of its people are found; a few pairs are one person boxed twice.")


def _nice_length(span_m: float) -> float:
    """A round scale-bar length about a fifth of the map's width."""
    target = span_m / 5
    base = 10 ** np.floor(np.log10(max(target, 1.0)))
    return float(max(m * base for m in (1, 2, 5) if m * base <= target) if target >= base else base)


#: where a label may go, in points from its camera: rings at growing distances, eight directions each
_LABEL_RINGS_PT = (10.0, 28.0, 48.0, 70.0)
_LABEL_ANGLES = np.radians([45, -45, 135, -135, 0, 180, 90, -90])


def label_cameras(ax, xy: np.ndarray, texts: list[str], markers_xy: np.ndarray, markers_radius_pt: np.ndarray) -> list:
    """Label the cameras at ``xy`` (data coordinates, most important first), each at the first place on
    :data:`_LABEL_RINGS_PT` where its text overlaps no label placed before it, no camera marker (circles of
    ``markers_radius_pt``) and stays inside the axes, with a leader line to its camera: a city's busiest cameras
    sit a few hundred metres apart, a few points on the map, so labels at fixed sides overlapped. Falls back to
    the least crowded place when none is free. Returns the annotations."""
    fig = ax.figure
    renderer = fig.canvas.get_renderer()
    to_px = ax.transData.transform
    pt = fig.dpi / 72.0
    marker_px = to_px(markers_xy) if len(markers_xy) else np.zeros((0, 2))
    marker_r = np.asarray(markers_radius_pt, float) * pt
    axes_box = ax.get_window_extent(renderer)
    placed, labels = [], []
    for (x, y), text in zip(xy, texts):
        ann = ax.annotate(text, (x, y), xytext=(0, 0), textcoords="offset points", fontsize=7, zorder=4,
                          arrowprops=dict(arrowstyle="-", lw=0.5, color="0.3", shrinkA=0, shrinkB=2))
        best = None
        for radius in _LABEL_RINGS_PT:
            for angle in _LABEL_ANGLES:
                dx, dy = radius * np.cos(angle), radius * np.sin(angle)
                ann.set_position((dx, dy))
                ann.set_horizontalalignment("left" if dx > 1 else "right" if dx < -1 else "center")
                ann.set_verticalalignment("bottom" if dy > 1 else "top" if dy < -1 else "center")
                box = _text_extent(ann, renderer)
                clash = sum(box.overlaps(b) for b in placed) + _box_hits_circles(box, marker_px, marker_r)
                inside = (box.x0 >= axes_box.x0 and box.x1 <= axes_box.x1 and box.y0 >= axes_box.y0
                          and box.y1 <= axes_box.y1)
                cost = (clash + (0 if inside else 100), radius)
                if best is None or cost < best[0]:
                    best = (cost, (dx, dy), ann.get_horizontalalignment(), ann.get_verticalalignment(), box)
            if best[0][0] == 0:
                break
        _, position, ha, va, box = best
        ann.set_position(position)
        ann.set_horizontalalignment(ha)
        ann.set_verticalalignment(va)
        placed.append(box)
        labels.append(ann)
    return labels


def _text_extent(annotation, renderer):
    """An annotation's text in display pixels, without its leader line (which runs to the camera)."""
    from matplotlib.text import Text

    annotation.update_positions(renderer)  # places the text's transform at its offset from the point
    return Text.get_window_extent(annotation, renderer)


def _box_hits_circles(box, centres: np.ndarray, radii: np.ndarray) -> int:
    """How many circles (display pixels) a text's window extent overlaps."""
    if not len(centres):
        return 0
    nearest = np.clip(centres, [box.x0, box.y0], [box.x1, box.y1])
    return int((np.hypot(*(centres - nearest).T) < radii).sum())


def draw_map(path: Path, cameras: pd.DataFrame, background: pd.DataFrame | None, title: str) -> Path:
    """Cameras sized and coloured by contact events, over every known camera (grey), with scale bar and north."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 8), dpi=110)
    if background is not None and len(background):
        ax.scatter(background["easting"], background["northing"], s=4, c="#c8c8c8", lw=0,
                   label=f"TfL JamCams ({len(background)})", zorder=1)
    ev = cameras["contact_events"].to_numpy(float)
    size = 30 + 400 * np.sqrt(ev / max(ev.max(), 1.0))
    sc = ax.scatter(cameras["easting"], cameras["northing"], s=size, c=ev, cmap="inferno_r", edgecolor="k",
                    lw=0.6, zorder=3, vmin=0, vmax=max(ev.max(), 1.0), label="analysed cameras")
    fig.colorbar(sc, ax=ax, shrink=0.7, label="contact events (< threshold) per day")
    top = cameras.nlargest(min(5, len(cameras)), "contact_events")
    pts = cameras[["easting", "northing"]].to_numpy(float)
    if background is not None and len(background):
        pts = np.vstack([pts, background[["easting", "northing"]].to_numpy(float)])
    lo, hi = np.nanmin(pts, 0), np.nanmax(pts, 0)
    pad = max(float((hi - lo).max()) * 0.08, 300.0)
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal")
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    bar = _nice_length(x1 - x0)
    bx, by = x0 + 0.05 * (x1 - x0), y0 + 0.05 * (y1 - y0)
    ax.plot([bx, bx + bar], [by, by], color="k", lw=3, zorder=5)
    ax.text(bx + bar / 2, by + 0.015 * (y1 - y0), f"{bar / 1000:g} km" if bar >= 1000 else f"{bar:g} m",
            ha="center", va="bottom", fontsize=9, zorder=5)
    ax.annotate("N", xy=(0.94, 0.95), xytext=(0.94, 0.83), xycoords="axes fraction", ha="center", va="center",
                fontsize=12, fontweight="bold", arrowprops=dict(arrowstyle="-|>", color="k", lw=1.5))
    ax.set_xlabel("easting (m, EPSG:27700)")
    ax.set_ylabel("northing (m, EPSG:27700)")
    ax.set_title(title, fontsize=11)
    ax.legend(loc="upper left", fontsize=8, markerscale=0.5)
    fig.tight_layout()
    # labels last, on the final layout: their clashes are measured in the figure's pixels
    label_cameras(ax, top[["easting", "northing"]].to_numpy(float), top["camera_id"].astype(str).tolist(),
                  cameras[["easting", "northing"]].to_numpy(float), np.sqrt(size / np.pi))
    fig.text(0.99, 0.01, ATTRIBUTION + " · north arrow: grid north", ha="right", va="bottom", fontsize=7)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return path


#: columns whose one-decimal default would say nothing: WGS84 degrees (0.1 deg is ~10 km) and shares
_COLUMN_FORMATS = {"lon": "{:.5f}".format, "lat": "{:.5f}".format, "exposed_share": "{:.0%}".format,
                   "calibration_confidence": "{:.2f}".format, "scale_rel_error": "{:.1%}".format,
                   "along_road_rel_error": "{:.1%}".format, "across_road_rel_error": "{:.1%}".format}


#: what a cell with no value shows (a camera without a heading, a clip without walkers), not "None" or "NaN"
MISSING = "—"


def _table_html(df: pd.DataFrame) -> str:
    def or_missing(format_value):
        return lambda v: MISSING if pd.isna(v) else format_value(v)

    formatters = {c: or_missing(f) for c, f in _COLUMN_FORMATS.items() if c in df}
    # None in a column of no number type (a missing heading; a value no clip stated) prints "None"
    text = [c for c in df.columns if c not in formatters and not pd.api.types.is_numeric_dtype(df[c])]
    df = df.assign(**{c: df[c].fillna(MISSING) for c in text})
    return df.to_html(index=False, border=0, classes="t", float_format=lambda v: f"{v:,.1f}", escape=True,
                      formatters=formatters, na_rep=MISSING)


def _with_range(cams: pd.DataFrame, count: str) -> str:
    """"92 (61-140 within the cameras' stated distance errors)": the day's total and its range, each camera
    counted at its low and high bound (a camera that states no error at its own count in both)."""
    total = int(cams[count].sum())
    low, high = (int(cams[f"{count}_{b}"].astype(float).fillna(cams[count]).sum()) for b in ("low", "high"))
    return f"{total:,} ({low:,}–{high:,} within the cameras' stated distance errors)"


def _off_map_note(cams: pd.DataFrame) -> str:
    """Which cameras were counted without a heading (their contacts are measured, their road users not mapped)."""
    off = cams.loc[cams["on_map"].eq(False), "camera_id"].astype(str).tolist() if "on_map" in cams else []
    if not off:
        return ""
    return (f"<p><i>on_map</i> false ({len(off)} of {len(cams)} cameras: {html.escape(', '.join(off))}): the camera "
            "has no heading (TfL publishes none; set <code>heading_deg</code> or "
            "<code>calibration.road_bearing_deg</code> in the manifest). Its contacts are measured in its own "
            "bird's-eye metres and counted here, at the camera's position; its road users, tracks and occupancy "
            "are not placed on the map.</p>")


def write_report(out_dir: Path | str, day: str, cameras: pd.DataFrame, hourly: pd.DataFrame,
                 background: pd.DataFrame | None = None, threshold_m: float = 2.0,
                 gpkg_files: list[Path] | None = None, problems: list[str] | None = None) -> dict[str, Path]:
    """Write ``contacts_hourly.csv``, ``cameras.csv``, ``top_cameras.csv``, ``map.png`` and ``report.html``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = {}
    hourly_cols = ["camera_id", "hour_start_utc", "pair_instants", "contact_events", "people_exposed",
                   "people_observed", "person_s", "contact_s", *OBSERVED_FIELDS.values()]
    hourly = hourly[hourly_cols] if len(hourly) else pd.DataFrame(columns=hourly_cols)
    cam_cols = ["camera_id", "name", "easting", "northing", "lon", "lat", "on_map", "heading_deg", "heading_source",
                "clips", "observations", "tracks", "people_observed", *OBSERVED_FIELDS.values(), "people_exposed",
                "pair_instants",
                "contact_events", "contact_events_low",
                "contact_events_high", "pair_instants_low", "pair_instants_high", "contact_s",
                "visible_area_m2", "area_source", "calibration_confidence", "unstable_focal_clips", "prior_focal_clips",
                "moved_clips", "implausible_speed_clips", "walking_mps", "camera_height_m", "camera_height_spread", "scale_rel_error",
                "along_road_rel_error", "across_road_rel_error"]
    cams = cameras.reindex(columns=cam_cols)
    with np.errstate(invalid="ignore", divide="ignore"):
        cams["exposed_share"] = np.where(cams["people_observed"] > 0,
                                         cams["people_exposed"] / cams["people_observed"], np.nan)
    top = cams.sort_values(["contact_events", "pair_instants"], ascending=False).head(TOP_N)
    for name, df in (("contacts_hourly.csv", hourly), ("cameras.csv", cams), ("top_cameras.csv", top)):
        files[name] = write_csv(df, out / name)
    if len(cams):
        files["map.png"] = draw_map(out / "map.png", cams, background,
                                    f"Pedestrian contacts closer than {threshold_m:g} m — {day}")
    totals = {"cameras analysed": len(cams), "people observed": int(cams["people_observed"].sum()),
              "people within {:g} m of another".format(threshold_m): int(cams["people_exposed"].sum()),
              "contact events": _with_range(cams, "contact_events"),
              "pair-instants": _with_range(cams, "pair_instants"),
              "other road users tracked": ", ".join(f"{f.split('_')[0]} {int(cams[f].sum()):,}"
                                                    for f in OBSERVED_FIELDS.values())}
    by_hour = (hourly.groupby("hour_start_utc")[["contact_events", "pair_instants", "people_exposed",
                                                 "people_observed"]].sum().reset_index()
               if len(hourly) else pd.DataFrame())
    links = "".join(f'<li><a href="{html.escape(p.name)}">{html.escape(p.name)}</a></li>'
                    for p in (gpkg_files or []))
    issues = "".join(f"<li>{html.escape(p)}</li>" for p in (problems or []))
    page = f"""<!doctype html><html lang="en"><head><meta charset="utf-8">
<title>topview exposure report {html.escape(day)}</title>
<style>body{{font-family:sans-serif;max-width:1000px;margin:2em auto;color:#222}}
table.t{{border-collapse:collapse;font-size:13px}} table.t td,table.t th{{padding:3px 8px;border-bottom:1px solid #ddd;
text-align:right}} footer{{color:#666;font-size:12px;margin-top:3em}}</style></head><body>
<h1>Pedestrian proximity — {html.escape(day)}</h1>
<p>Pairs of people closer than <b>{threshold_m:g} m</b> on the ground at the same instant, from TfL JamCam clips
through topview (detection, tracking, VP-derived metric bird's-eye view, trajectory cleaning). A <i>contact event</i>
is one pair's run of such instants (gaps up to 1 s joined); <i>pair-instants</i> count every pair at every instant.</p>
<p><b>Read the counts as a floor.</b> {html.escape(PEOPLE_RECALL_NOTE)}</p>
<ul>{''.join(f'<li>{html.escape(k)}: <b>{v:,}</b></li>' if isinstance(v, int) else
             f'<li>{html.escape(k)}: <b>{html.escape(v, quote=False)}</b></li>' for k, v in totals.items())}</ul>
<h2>Map</h2><img src="map.png" alt="map of cameras sized by contact events" style="max-width:100%">
<h2>Top cameras</h2>{_table_html(top)}
<p><i>unstable_focal_clips</i>: clips whose automatic focal length moved more than 20% when the view was resampled
by half a pixel; <i>prior_focal_clips</i>: clips whose view showed nothing to measure the focal length on, which took
the {DEFAULT_HFOV_DEG:.0f}&deg; field-of-view prior; <i>moved_clips</i>: clips in which the camera was panned, zoomed or switched to another
preset, or showed no view for a while, of which only the view held longest was placed; <i>implausible_speed_clips</i>: clips where over 5% of the measured speeds were faster than
the road user can move, a wrong scale or horizon; <i>walking_mps</i>: how fast its people walk under its
calibration (the median of each walker's median speed; ETH's annotated walkers walk 1.5 m/s, crowds slower, so outside
0.9-2 m/s its distances along their paths are likely off); <i>camera_height_spread</i>: the tallest over the lowest camera
height its clips were calibrated at, where one pole has one height (1.5 or more: the clips disagree on the camera);
<i>scale_rel_error</i>: the largest relative error its clips' road-user and lane evidence states for the scale, and
so for every distance (on the 12 BrnoCompSpeed stills the true scale lay within one such error on 7 views and
within two on 11: read it as a lower bound); <i>along_road_rel_error</i> and
<i>across_road_rel_error</i>: the same for distances along the road (and so speeds) and across it, with the focal
length's share added (on those stills the true scale lay within one of them on three quarters of the views and
within two on all); <i>contact_events_low / _high</i> and <i>pair_instants_low / _high</i>: the counts were every
distance of the camera shorter or longer by the larger of those two errors (as a log: exp(&plusmn;error)), the
range its calibration allows.
Their distances, and so their contacts, are uncertain (a camera with four or more surveyed ground points is not).</p>
{_off_map_note(cams)}
<h2>By hour (all cameras, UTC)</h2>{_table_html(by_hour) if len(by_hour) else '<p>no observations</p>'}
<h2>Files</h2><ul><li><a href="contacts_hourly.csv">contacts_hourly.csv</a> (per camera per hour)</li>
<li><a href="cameras.csv">cameras.csv</a></li><li><a href="top_cameras.csv">top_cameras.csv</a></li>{links}</ul>
{f'<h2>Problems</h2><ul>{issues}</ul>' if issues else ''}
<footer>{ATTRIBUTION}. Coordinates EPSG:27700 (British National Grid).</footer></body></html>"""
    with atomic_path(out / "report.html") as tmp:
        tmp.write_text(page)
    files["report.html"] = out / "report.html"
    return files
