"""A seeded street scene: camera, road layout, buildings, furniture and road users moving along paths.

Everything is in the world frame of :mod:`topview.camera.pinhole` (metres, Z up, road along +Y). Nothing here
draws; :mod:`topview.synth.render` turns a :class:`Scene` into pixels.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from topview.camera.pinhole import PinholeCamera

#: length, width, height (m) and typical speed range (m/s) per rendered kind; ``cls`` is the road-user class.
KINDS = {
    "car": dict(cls="car", size=(4.5, 1.8, 1.5), speed=(7.0, 12.0)),
    "van": dict(cls="car", size=(5.2, 2.0, 2.2), speed=(7.0, 11.0)),
    "truck": dict(cls="truck", size=(8.5, 2.5, 3.4), speed=(6.0, 9.0)),
    "bus": dict(cls="bus", size=(11.2, 2.55, 4.4), speed=(5.0, 8.0)),
    "motorcycle": dict(cls="motorcycle", size=(2.1, 0.8, 1.5), speed=(8.0, 12.0)),
    "bicycle": dict(cls="bicycle", size=(1.8, 0.6, 1.75), speed=(4.0, 6.5)),
    "person": dict(cls="person", size=(0.45, 0.55, 1.72), speed=(1.1, 1.6)),
}
VEHICLE_MIX = (("car", 0.62), ("van", 0.14), ("truck", 0.08), ("bus", 0.08), ("motorcycle", 0.08))


@dataclass
class Path:
    """A polyline path on the ground and a distance-along-path profile over time."""

    xy: np.ndarray  # (P, 2) dense polyline
    s_of_t: np.ndarray  # (F,) metres along the path at each frame

    def states(self) -> np.ndarray:
        """(F, 3): x, y, heading (rad, 0 = +Y, positive toward +X) per frame."""
        seg = np.diff(self.xy, axis=0)
        cum = np.concatenate([[0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))])
        s = np.clip(self.s_of_t, 0, cum[-1])
        x = np.interp(s, cum, self.xy[:, 0])
        y = np.interp(s, cum, self.xy[:, 1])
        idx = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg) - 1)
        heading = np.arctan2(seg[idx, 0], seg[idx, 1])
        return np.column_stack([x, y, heading])


@dataclass
class Agent:
    kind: str
    size: tuple[float, float, float]
    colour: tuple[int, int, int]
    path: Path

    @property
    def cls(self) -> str:
        return KINDS[self.kind]["cls"]


@dataclass
class Layout:
    lane_width: float
    lanes_each_way: int
    cycle_lane: float
    parking_side: int  # -1 left (x<0), +1 right, 0 none
    pavement: float
    junction_y: float | None
    junction_half_width: float
    length: float = 160.0

    @property
    def carriageway(self) -> float:
        """Half-width of the traffic lanes (x from -this to +this)."""
        return self.lanes_each_way * self.lane_width

    def edge(self, side: int) -> float:
        """|x| of the kerb on ``side`` (cycle lane and any parking strip included)."""
        return self.carriageway + self.cycle_lane + (2.2 if self.parking_side == side else 0.0)

    def building_line(self, side: int) -> float:
        return self.edge(side) + self.pavement


@dataclass
class Building:
    side: int
    y0: float
    y1: float
    height: float
    depth: float
    colour: tuple[int, int, int]


@dataclass
class Scene:
    seed: int
    camera: PinholeCamera
    layout: Layout
    buildings: list[Building]
    furniture: list[tuple[float, float]]  # lamp posts (x, y)
    agents: list[Agent]
    fps: float
    frames: int
    weather: str
    close_pairs: list[tuple[int, int, float]] = field(default_factory=list)  # agent ids, lateral gap (m)


def _straight(x: float, y0: float, y1: float) -> np.ndarray:
    return np.array([[x, y0], [x, y1]])


def _turn(x: float, direction: int, y_turn: float, radius: float, left: bool, far: float = 120.0) -> np.ndarray:
    """Drive along x in ``direction`` (+1: +Y), turn by a quarter circle at y_turn, leave along +-X."""
    sign = -1 if left else 1  # left turn when driving +Y goes toward -X
    if direction < 0:
        sign = -sign
    a = np.linspace(0, np.pi / 2, 16)
    cx = x + sign * radius
    arc = np.column_stack([cx - sign * radius * np.cos(a), y_turn + direction * radius * np.sin(a)])
    start = np.array([[x, y_turn - direction * 200.0]])
    end = np.array([[cx + sign * far, y_turn + direction * radius]])
    return np.vstack([start, arc, end])


def _profile(frames: int, fps: float, s0: float, speed: float, t_go: float = 0.0) -> np.ndarray:
    t = np.arange(frames) / fps
    return s0 + speed * np.clip(t - t_go, 0, None)


def make_scene(seed: int, frames: int = 250, size: tuple[int, int] = (352, 288), weather: str = "day",
               fps: float = 25.0, n_close_pairs: int | None = None) -> Scene:
    """Draw a scene from ``seed``: camera, layout, buildings and road users (all reproducible)."""
    if weather not in ("day", "night", "rain"):
        raise ValueError(f"weather must be day, night or rain, got {weather!r}")
    rng = np.random.default_rng(seed)
    layout = Layout(lane_width=float(rng.uniform(3.0, 3.6)), lanes_each_way=int(rng.integers(1, 3)),
                    cycle_lane=float(rng.choice([0.0, 1.5])), parking_side=int(rng.choice([-1, 0, 1])),
                    pavement=float(rng.uniform(2.5, 5.0)), junction_y=float(rng.uniform(35, 70)) if rng.random() < 0.5
                    else None, junction_half_width=float(rng.uniform(4.5, 7.0)))
    side = int(rng.choice([-1, 1]))
    width, height = size
    hfov = np.radians(rng.uniform(45, 70))
    camera = PinholeCamera(width=width, height=height, focal_px=float(width / 2 / np.tan(hfov / 2)),
                           height_m=float(rng.uniform(4, 12)), tilt_deg=float(rng.uniform(9, 22)),
                           yaw_deg=float(-side * rng.uniform(0, 22)), roll_deg=float(rng.uniform(-2, 2)),
                           x_m=float(side * (layout.edge(side) + rng.uniform(0.3, layout.pavement * 0.8))))
    buildings = []
    for s in (-1, 1):
        y = -30.0
        while y < layout.length:
            w = float(rng.uniform(8, 22))
            jy = layout.junction_y
            if jy is not None and y < jy + layout.junction_half_width + 3 and y + w > jy - layout.junction_half_width - 3:
                y = jy + layout.junction_half_width + 3
                continue
            grey = rng.integers(90, 200)
            tint = rng.integers(-25, 25, 3)
            buildings.append(Building(s, y, y + w, float(rng.uniform(9, 26)), 10.0,
                                      tuple(int(np.clip(grey + t, 40, 235)) for t in tint)))
            y += w + float(rng.uniform(0, 1.5))
    furniture = [(s * (layout.edge(s) + 0.5), float(y)) for s in (-1, 1)
                 for y in np.arange(rng.uniform(0, 15), layout.length, rng.uniform(18, 30))]
    agents: list[Agent] = []

    def colour(kind: str) -> tuple[int, int, int]:
        if kind == "bus":
            return (40, 40, 200)  # London red, BGR
        if kind == "person":
            return tuple(int(c) for c in rng.integers(30, 200, 3))
        palette = [(30, 30, 30), (220, 220, 220), (180, 180, 180), (40, 40, 160), (140, 80, 20), (60, 60, 90),
                   (200, 200, 200), (20, 90, 20), (120, 120, 120)]
        return palette[int(rng.integers(len(palette)))]

    # vehicles: per lane, one speed (no overtaking inside a lane); UK: +Y traffic keeps to x < 0
    for direction in (1, -1):
        for lane in range(layout.lanes_each_way):
            x = -direction * (lane + 0.5) * layout.lane_width
            speed = float(rng.uniform(7, 12))
            queued = lane == 0 and direction == 1 and rng.random() < 0.4
            t_go = float(rng.uniform(2, 20)) if queued else 0.0
            s = 200.0 - 25.0 + float(rng.uniform(-5, 5))  # path coordinates start 200 m behind y = 0
            stop = (layout.junction_y or 60.0) - layout.junction_half_width - 2
            while s < 200.0 + layout.length:
                kind = str(rng.choice([k for k, _ in VEHICLE_MIX], p=[p for _, p in VEHICLE_MIX]))
                L = KINDS[kind]["size"][0]
                y_front = (s - 200.0) * direction
                if queued and direction * y_front > stop:
                    break
                turning = layout.junction_y is not None and rng.random() < 0.25 and lane == 0
                if turning:
                    path_xy = _turn(x, direction, layout.junction_y - direction * layout.junction_half_width * 0.0,
                                    radius=float(rng.uniform(5, 8)), left=True)
                else:
                    path_xy = _straight(x, -200.0 * direction, (200.0 + layout.length) * direction)
                v = KINDS[kind]["speed"]
                agents.append(Agent(kind, KINDS[kind]["size"], colour(kind),
                                    Path(path_xy, _profile(frames, fps, s, min(speed, v[1]), t_go))))
                s += L + (float(rng.uniform(1.5, 3.0)) if queued else float(rng.uniform(8, 30)))
    # parked cars along the parking strip
    if layout.parking_side:
        x = layout.parking_side * (layout.carriageway + layout.cycle_lane + 1.1)
        y = float(rng.uniform(5, 15))
        while y < 90:
            agents.append(Agent("car", KINDS["car"]["size"], colour("car"),
                                Path(_straight(x, y, y + 1), np.zeros(frames))))
            y += 4.5 + float(rng.uniform(1.0, 6.0))
    # cyclists in the cycle lanes (or at the kerb)
    for direction in (1, -1):
        x = -direction * (layout.carriageway + max(layout.cycle_lane, 1.0) / 2)
        for _ in range(int(rng.integers(0, 3))):
            agents.append(Agent("bicycle", KINDS["bicycle"]["size"], colour("person"),
                                Path(_straight(x, -200.0 * direction, (200 + layout.length) * direction),
                                     _profile(frames, fps, 200 + float(rng.uniform(-10, 80)),
                                              float(rng.uniform(*KINDS["bicycle"]["speed"]))))))
    # pedestrians: walkers, standing groups, planted close pairs
    def pavement_x(s: int, u: float) -> float:
        return s * (layout.edge(s) + 0.4 + u * (layout.pavement - 0.8))

    for s in (-1, 1):
        for _ in range(int(rng.integers(4, 10))):
            d = int(rng.choice([-1, 1]))
            y0 = float(rng.uniform(-5, 90))
            agents.append(Agent("person", KINDS["person"]["size"], colour("person"),
                                Path(_straight(pavement_x(s, rng.random()), y0 - 200 * d, y0 + 200 * d),
                                     _profile(frames, fps, 200, float(rng.uniform(1.1, 1.6))))))
        for _ in range(int(rng.integers(0, 2))):
            cx, cy = pavement_x(s, 0.5), float(rng.uniform(5, 50))
            for _ in range(int(rng.integers(2, 5))):
                px, py = cx + rng.uniform(-0.6, 0.6), cy + rng.uniform(-0.9, 0.9)
                agents.append(Agent("person", KINDS["person"]["size"], colour("person"),
                                    Path(_straight(px, py, py + 1), np.zeros(frames))))
    close_pairs = []
    n_pairs = int(rng.integers(1, 4)) if n_close_pairs is None else n_close_pairs
    for _ in range(n_pairs):
        s, d = int(rng.choice([-1, 1])), int(rng.choice([-1, 1]))
        gap = float(rng.uniform(0.7, 1.6))
        x0 = pavement_x(s, 0.3)
        y0 = float(rng.uniform(0, 60))
        speed = float(rng.uniform(1.0, 1.4))
        ids = []
        for dx in (0.0, gap):
            ids.append(len(agents))
            agents.append(Agent("person", KINDS["person"]["size"], colour("person"),
                                Path(_straight(x0 + s * dx, y0 - 200 * d, y0 + 200 * d),
                                     _profile(frames, fps, 200, speed))))
        close_pairs.append((ids[0], ids[1], gap))
    return Scene(seed, camera, layout, buildings, furniture, agents, fps, frames, weather, close_pairs)
