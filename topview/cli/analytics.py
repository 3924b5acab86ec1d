"""`topview analytics` and `report`: positions in, GeoPackages and the day report out."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from topview.cli.inputs import load_manifest_or_default, manifest_and_day, unwritable


def _analytics_config(args, manifest):
    from topview.analytics.camera_day import AnalyticsConfig

    return AnalyticsConfig(cell_m=args.cell or manifest.analytics.grid_cell_m,
                           threshold_m=args.threshold or manifest.analytics.proximity_threshold_m,
                           classes=tuple(args.classes), clean=not args.no_clean,
                           min_event_s=(manifest.analytics.min_event_s if args.min_event is None else args.min_event))


def cmd_analytics(args: argparse.Namespace) -> int:
    import json
    from datetime import datetime, timezone

    import geopandas as gpd
    import pandas as pd

    from topview.analytics.camera_day import analyse_camera
    from topview.analytics.positions import BNG, PositionsError, check_positions, to_bng
    from topview.analytics.proximity import EPOCH
    from topview.geo.transform import lonlat_to_bng
    from topview.io.manifest import ManifestError
    from topview.outputs.geopackage import write_geopackage
    from topview.outputs.tables import write_csv

    try:
        manifest = load_manifest_or_default(args.manifest)
        src = Path(args.positions)
        if not src.exists():
            raise PositionsError(f"{src}: no such file")
        try:
            table = pd.read_csv(src) if src.suffix.lower() in (".csv", ".txt") else pd.read_parquet(src)
        except Exception as err:  # noqa: BLE001 - pyarrow/pandas raise many types for a bad file
            raise PositionsError(f"{src}: not a readable Parquet/CSV table ({err})") from err
        pos = to_bng(check_positions(table, str(src)), args.crs)
        origin = EPOCH
        if args.start:
            origin = datetime.fromisoformat(args.start)
            origin = origin if origin.tzinfo else origin.replace(tzinfo=timezone.utc)
        cam = manifest.camera_table().get(args.camera)
        attrs = {}
        if cam is not None and cam.has_position:
            e, n = lonlat_to_bng(cam.lon, cam.lat)
            attrs = {"name": cam.name, "lon": cam.lon, "lat": cam.lat, "easting": float(e), "northing": float(n),
                     "heading_deg": cam.heading_deg}
        area = None
        if args.area:
            shapes = gpd.read_file(args.area)
            shapes = shapes.set_crs(args.crs) if shapes.crs is None else shapes
            area = shapes.to_crs(BNG).union_all()
    except (PositionsError, ManifestError, ValueError, OSError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if problem := unwritable(args.out):
        print(f"error: {problem}", file=sys.stderr)
        return 2
    result = analyse_camera(pos, args.camera, origin, attrs, area, _analytics_config(args, manifest))
    out = Path(args.out)
    path = write_geopackage(out / f"{args.camera}.gpkg", result.layers,
                            {"camera_id": args.camera, "source": str(src), "input_crs": args.crs})
    write_csv(result.hourly, out / f"{args.camera}_hourly.csv")
    summary = {k: v for k, v in result.summary.items() if k not in ("lon", "lat")}
    print(json.dumps({"gpkg": str(path), **summary, "cleaning": result.cleaning.as_dict()}, indent=2, default=str))
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    from topview.daily import report_day

    manifest, day = manifest_and_day(args)
    if manifest is None:
        return 2
    if problem := unwritable(args.out):
        print(f"error: {problem}", file=sys.stderr)
        return 2
    result, files = report_day(manifest, day, args.out, runs_root=args.runs,
                               config=_analytics_config(args, manifest))
    for p in result.problems:
        print(f"warning: {p}", file=sys.stderr)
    if result.cameras.empty:
        root = args.runs or manifest.resolve(manifest.outputs.root)
        print(f"error: no runs of a camera with a position and road users on {day} under {root}", file=sys.stderr)
        return 1
    print(f"{len(result.cameras)} cameras, {int(result.cameras['contact_events'].sum())} contact events -> "
          f"{files['report.html']}")
    return 0
