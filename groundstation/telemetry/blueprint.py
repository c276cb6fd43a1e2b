"""The recording's default Rerun blueprint and styles: what a person sees when opening a flight.

Left: the map (an orthographic top-down ``Spatial2DView`` of ``/map``, north up, fitted to the
scene) with a tab for the 3D view; the event log below it. Right: one plot per family of
quantities, each in one unit: position errors (m), secrecy (bps/Hz), then tabs for the estimator
(NEES, position sigma in m, wind in m/s) and for the vehicle and the link (velocity in m/s,
message rates in Hz, telemetry age in s, armed/mode/landed). The time panel is on ``sim_time``
with the mission window selected, and the plots show that window.

The map's trails grow with the time cursor: the trail entities have a visible time range from
the start to the cursor; the current position, the reference and the MPC prediction are
latest-at (the value at the cursor).
"""

from __future__ import annotations

import rerun as rr
import rerun.blueprint as rrb

# ----------------------------------------------------------------------------------- colours
ORANGE = [255, 150, 0]  # planned path, reference
BLUE = [30, 100, 240]  # flown (true) path, true values in plots
MAGENTA = [200, 0, 190]  # estimated path, estimated values in plots
GREY_BLUE = [120, 150, 190]  # GPS fixes
CYAN = [0, 185, 200]  # MPC prediction
GREEN = [0, 150, 60]  # Bob, the legitimate receiver
RED = [215, 30, 30]  # Eve, the eavesdropper
DARK = [70, 70, 70]  # base station, start, end

NODE_STYLE = {  # name -> (label, colour)
    "bs": ("BS (base station)", DARK),
    "bob": ("Bob (user)", GREEN),
    "eve": ("Eve (eavesdropper)", RED),
    "start": ("start", DARK),
    "end": ("end", DARK),
}
LEGEND = (  # map legend rows: (label, colour, width in UI points)
    ("planned path", ORANGE, 1.8),
    ("flown path, true (to the cursor)", BLUE, 4.0),
    ("estimated path, EKF (to the cursor)", MAGENTA, 1.0),
    ("GPS fixes (last 10 s)", GREY_BLUE, 1.5),
    ("MPC prediction", CYAN, 2.5),
    ("whole flight, true (thin)", BLUE + [110], 1.0),
)
# Static styles of the map and 3D entities whose positions are logged over time (the rows carry
# positions only): entity -> archetype keyword arguments (radii in UI points).
STYLES = {
    # layered so that all three show where they coincide: flown (wide) under planned under estimate
    "map/truth/trail": ("strips2", {"colors": [BLUE], "radii": 4.0, "draw_order": 22.0}),
    "map/truth/path": ("strips2", {"colors": [BLUE + [110]], "radii": 1.0, "draw_order": 12.0}),
    "map/estimate/trail": ("strips2", {"colors": [MAGENTA], "radii": 1.0, "draw_order": 24.0}),
    "map/estimate/covariance_2sigma": (
        "strips2",
        {"colors": [MAGENTA + [140]], "radii": 0.8, "draw_order": 25.0},
    ),
    "map/control/predicted_path": ("strips2", {"colors": [CYAN], "radii": 2.5, "draw_order": 26.0}),
    # the remainder of an applied in-flight replan (dashed look: the plan's orange, translucent)
    "map/plan/replan": ("strips2", {"colors": [ORANGE + [170]], "radii": 3.0, "draw_order": 21.0}),
    "map/gps/fixes": ("points2", {"colors": [GREY_BLUE], "radii": 1.5, "draw_order": 15.0}),
    # only the UAV is labelled: the three points coincide when the flight tracks (labels would
    # collide); the legend's colours name the reference (orange) and the estimate (magenta)
    "map/reference/position": (
        "points2",
        {"colors": [ORANGE], "radii": 5.0, "draw_order": 40.0},
    ),
    "map/estimate/position": (
        "points2",
        {"colors": [MAGENTA], "radii": 4.0, "draw_order": 41.0},
    ),
    "map/truth/position": (
        "points2",
        {
            "colors": [BLUE],
            "radii": 5.0,
            "labels": ["UAV (true)"],
            "show_labels": True,
            "draw_order": 42.0,
        },
    ),
    "world/truth/position": ("points3", {"colors": [BLUE], "radii": 1.5}),
    "world/estimate/position": ("points3", {"colors": [MAGENTA], "radii": 1.2}),
    "world/reference/position": ("points3", {"colors": [ORANGE], "radii": 4.0}),
    "world/telemetry/gps_fix": ("points3", {"colors": [GREY_BLUE], "radii": 1.0}),
    "world/telemetry/global_position": ("points3", {"colors": [[150, 150, 150]], "radii": 1.0}),
    "world/control/predicted_path": ("strips3", {"colors": [CYAN], "radii": 2.0}),
    "world/plan/replan": ("strips3", {"colors": [ORANGE + [170]], "radii": 2.0}),
    "world/estimate/covariance_2sigma": ("strips3", {"colors": [MAGENTA], "radii": 0.8}),
}
TRAILS = ("/map/truth/trail", "/map/estimate/trail")
RECENT = {"/map/gps/fixes": 10.0}  # entity -> seconds of history shown


def entity_styles():
    """(entity, archetype) of :data:`STYLES`, to log statically once per recording."""
    kinds = {
        "strips2": rr.LineStrips2D,
        "points2": rr.Points2D,
        "strips3": rr.LineStrips3D,
        "points3": rr.Points3D,
    }
    for entity, (kind, kw) in STYLES.items():
        kw = dict(kw)
        kw["radii"] = ui(kw["radii"])
        yield entity, kinds[kind].from_fields(**kw)


def ui(points: float):
    """A radius in UI points (constant on screen whatever the zoom)."""
    return rr.Radius.ui_points(points)


def en_of(n_m: float, e_m: float) -> list[float]:
    """Map coordinates of a NED point: x = east, y = -north (the 2D view's y axis points down)."""
    return [float(e_m), -float(n_m)]


# Plot styles: entity -> (legend names, colours, which instances are shown).
SERIES: dict[str, tuple[list[str], list[list[int]], list[bool] | None]] = {
    "metrics/tracking_error_m": (["tracking error |true - reference|"], [BLUE], None),
    "metrics/estimate_error_m": (["estimate error |estimate - true|"], [MAGENTA], None),
    "secrecy/planned_bps_hz": (["planned"], [ORANGE], None),
    "secrecy/flown_bps_hz": (["flown (true position)"], [BLUE], None),  # wide: under planned
    "metrics/nees": (["NEES (2-D position; 2 expected)"], [MAGENTA], None),
    "estimate/position_sigma_ne_m": (
        ["sigma north (EKF)", "sigma east (EKF)"],
        [MAGENTA, [120, 0, 110]],
        None,
    ),
    "wind/true_ned_mps": (
        ["true wind north", "true wind east", "true wind down"],
        [BLUE, [0, 60, 140], [150, 170, 220]],
        [True, True, False],
    ),
    "wind/estimated_ne_mps": (
        ["estimated drift north", "estimated drift east"],
        [MAGENTA, [120, 0, 110]],
        None,
    ),
    "truth/velocity_ned_mps": (
        ["true velocity north", "true velocity east", "true velocity down"],
        [BLUE, [0, 60, 140], [150, 170, 220]],
        [True, True, False],
    ),
    "control/setpoint/v_north_mps": (["setpoint north"], [ORANGE], None),
    "control/setpoint/v_east_mps": (["setpoint east"], [[170, 90, 0]], None),
    "control/setpoint/v_down_mps": (["setpoint down"], [[240, 200, 120]], None),
    "link/rate_hz": (
        ["received (msg/s)", "sent (msg/s)", "lost (msg/s)"],
        [BLUE, ORANGE, RED],
        None,
    ),
    "link/telemetry_age_s": (["telemetry age"], [BLUE], None),
    "vehicle/armed": (["armed (0/1)"], [RED], None),
    "vehicle/custom_mode": (["mode (ArduCopter number)"], [BLUE], None),
    "vehicle/landed_state": (["landed state (MAV_LANDED_STATE)"], [GREEN], None),
    # series not in a default plot, named for whoever adds them
    "truth/position_ned_m": (["true north", "true east", "true down"], [BLUE, BLUE, BLUE], None),
    "tick/truth_ne_m": (["true north", "true east"], [BLUE, BLUE], None),
    "reference/position_ne_m": (["reference north", "reference east"], [ORANGE, ORANGE], None),
    "reference/velocity_ne_mps": (
        ["reference v north", "reference v east"],
        [ORANGE, ORANGE],
        None,
    ),
    "estimate/position_ned_m": (
        ["estimated north", "estimated east", "estimated down"],
        [MAGENTA] * 3,
        None,
    ),
    "estimate/velocity_ne_mps": (["estimated v north", "estimated v east"], [MAGENTA] * 2, None),
    "estimate/covariance_ne_m2": (["P_nn", "P_ne", "P_ee"], [MAGENTA] * 3, None),
    "telemetry/gps/fix_type_satellites": (["fix type", "satellites"], [DARK, GREY_BLUE], None),
    "link/counters": (
        ["received (total)", "sent (total)", "lost (total)"],
        [BLUE, ORANGE, RED],
        None,
    ),
}


WIDTHS = {"secrecy/flown_bps_hz": 4.0, "metrics/tracking_error_m": 2.0}  # px; others 1.5


def series_styles():
    """(entity, rr.SeriesLines) to log statically once per recording."""
    for entity, (names, colors, visible) in SERIES.items():
        kw = {"names": names, "colors": colors, "widths": [WIDTHS.get(entity, 1.5)] * len(names)}
        if visible is not None:
            kw["visible_series"] = visible
        yield entity, rr.SeriesLines(**kw)


# ---------------------------------------------------------------------------------- blueprint
def _plot(name, contents, *, window, legend=rrb.Corner2D.LeftTop, y_range=None):
    axis_x = None
    if window is not None:
        axis_x = rrb.TimeAxis(
            view_range=rrb.TimeRange(
                start=rrb.TimeRangeBoundary.absolute(seconds=window[0]),
                end=rrb.TimeRangeBoundary.absolute(seconds=window[1]),
            )
        )
    return rrb.TimeSeriesView(
        name=name,
        origin="/",
        contents=contents,
        axis_x=axis_x,
        axis_y=rrb.ScalarAxis(range=y_range) if y_range else None,
        plot_legend=rrb.PlotLegend(corner=legend),
    )


def default_blueprint(
    *,
    bounds_en_m: tuple[tuple[float, float], tuple[float, float]] | None = None,
    window_s: tuple[float, float] | None = None,
    eye: tuple[list[float], list[float]] | None = None,
) -> rrb.Blueprint:
    """The blueprint saved with the recording.

    ``bounds_en_m``: ((east_min, east_max), (north_min, north_max)) the map is fitted to;
    ``window_s``: (start, end) of the mission on ``sim_time`` (s), the plots' x range and the time
    panel's selection; ``eye``: (position, look_target) of the 3D camera, NED m. Each is left to
    the viewer's defaults when None (before the scene or the mission start are known).
    """
    bounds = None
    if bounds_en_m is not None:
        (e0, e1), (n0, n1) = bounds_en_m
        bounds = rrb.VisualBounds2D(x_range=[e0, e1], y_range=[-n1, -n0])
    trail = rrb.VisibleTimeRange(
        "sim_time",
        start=rrb.TimeRangeBoundary.infinite(),
        end=rrb.TimeRangeBoundary.cursor_relative(),
    )
    overrides = {path: trail for path in TRAILS}
    for path, span_s in RECENT.items():
        overrides[path] = rrb.VisibleTimeRange(
            "sim_time",
            start=rrb.TimeRangeBoundary.cursor_relative(seconds=-span_s),
            end=rrb.TimeRangeBoundary.cursor_relative(),
        )
    world_trails = {"/world/truth/position": trail, "/world/estimate/position": trail}
    eye_controls = None
    if eye is not None:
        eye_controls = rrb.EyeControls3D(
            kind=rrb.Eye3DKind.Orbital, position=eye[0], look_target=eye[1], eye_up=[0.0, 0.0, -1.0]
        )
    map_view = rrb.Spatial2DView(
        name="Map, top-down, north up (x: east m, y: south m)",
        origin="/map",
        visual_bounds=bounds,
        overrides=overrides,
    )
    view_3d = rrb.Spatial3DView(
        name="3D (NED, flight at altitude)",
        origin="/world",
        eye_controls=eye_controls,
        overrides=world_trails,
    )
    events = rrb.TextLogView(name="Events", origin="/", contents=["/vehicle/**", "/control/status"])
    w = window_s
    right = rrb.Vertical(
        _plot(
            "Position error (m)",
            ["/metrics/tracking_error_m", "/metrics/estimate_error_m"],
            window=w,
            legend=rrb.Corner2D.RightTop,
        ),
        _plot(
            "Secrecy rate per slot (bps/Hz)",
            ["/secrecy/planned_bps_hz", "/secrecy/flown_bps_hz"],
            window=w,
            legend=rrb.Corner2D.RightBottom,
        ),
        rrb.Tabs(
            _plot("Wind and drift (m/s)", ["/wind/**"], window=w),
            _plot("Estimator NEES (-)", ["/metrics/nees"], window=w),
            _plot("Estimator sigma (m)", ["/estimate/position_sigma_ne_m"], window=w),
            name="Estimator",
        ),
        rrb.Tabs(
            _plot(
                "Velocity (m/s)",
                [
                    "/truth/velocity_ned_mps",
                    "/control/setpoint/v_north_mps",
                    "/control/setpoint/v_east_mps",
                ],
                window=w,
            ),
            _plot("Link message rates (Hz)", ["/link/rate_hz"], window=w),
            _plot("Telemetry age (s)", ["/link/telemetry_age_s"], window=w),
            _plot(
                "Vehicle: armed, mode, landed",
                ["/vehicle/armed", "/vehicle/custom_mode", "/vehicle/landed_state"],
                window=None,
            ),
            name="Vehicle and link",
        ),
        row_shares=[3, 3, 3, 3],
    )
    left = rrb.Vertical(rrb.Tabs(map_view, view_3d, name="Map"), events, row_shares=[4, 1])
    time_panel = rrb.TimePanel(timeline="sim_time", state="collapsed")
    if w is not None:
        time_panel = rrb.TimePanel(
            timeline="sim_time",
            state="collapsed",
            time_selection=rrb.components.AbsoluteTimeRange(
                min=round(w[0] * 1e9), max=round(w[1] * 1e9)
            ),
        )
    return rrb.Blueprint(
        rrb.Horizontal(left, right, column_shares=[3, 2]),
        time_panel,
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
    )
