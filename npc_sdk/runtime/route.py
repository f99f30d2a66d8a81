"""Level 0: a route of waypoints with link kinds, and each NPC's progress along it (``spec/route.md``).

A route is what a host's navigation query gives: waypoints ``(x, y, z)`` from the start to the goal,
each with the kind of link that leads to it (``walk``, ``step_up``, ``jump_up``, ``drop``,
``gap_jump``; a NavMesh path with off-mesh links). It is baked without the props and characters that
move, so it can run through them: the policy follows it and walks around what is in the way.

:class:`RouteTracker` keeps one NPC's progress: the point of the route nearest to its feet (at its
level), searched in a window around the last progress and over the whole route when the NPC is far
from that window. From the progress come the features a route-guided policy sees
(:class:`RouteFeatures`): the lookahead target, the next link that asks for more than walking, the
remaining length, and ``off_route``, which a host answers by planning again. It also times the
progress: an NPC on its route that gains less than ``BLOCKED_PROGRESS`` metres in ``BLOCKED_SECONDS``
is ``blocked`` at a place the host's next route avoids (contract 1.3). numpy only.
"""

from __future__ import annotations

import bisect
import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass

import numpy as np

from npc_sdk.errors import ContractError, InputError
from npc_sdk.runtime.contract import (
    BLOCKED_AHEAD,
    BLOCKED_PROGRESS,
    BLOCKED_SECONDS,
    LINK_CODES,
    LINK_KINDS,
    NUM_LINK_KINDS,
    OFF_ROUTE_DISTANCE,
    OFF_ROUTE_HEIGHT,
    ROUTE_DISTANCE_SCALE,
    ROUTE_FIELDS,
    ROUTE_GOAL_HORIZON,
    ROUTE_HEIGHT_SCALE,
    ROUTE_LINK_HORIZON,
    ROUTE_LOOKAHEAD,
    ROUTE_REMAINING_SCALE,
)

__all__ = ["Route", "RouteFeatures", "RouteParams", "RouteTracker", "route_frame"]

WALK, STEP_UP, JUMP_UP, DROP, GAP_JUMP = (LINK_CODES[k] for k in LINK_KINDS)
_ACTION_LINKS = (JUMP_UP, DROP, GAP_JUMP)
"""Links that ask for more than walking: the lookahead stops at their start."""
_BEHIND = 5.0
"""The progress search window starts this many metres behind the last progress point..."""
_AHEAD = 15.0
"""...and ends this many metres ahead of it."""
_ROUTE_SIZE = sum(f.size for f in ROUTE_FIELDS)
_HEIGHT_SLACK = 0.3
"""Metres of height difference from a segment that cost nothing when matching the feet to the route."""


@dataclass(frozen=True)
class RouteParams:
    """How the progress along a route becomes features (the ``route`` metadata of a guided policy)."""

    lookahead: float = ROUTE_LOOKAHEAD
    link_horizon: float = ROUTE_LINK_HORIZON
    distance_scale: float = ROUTE_DISTANCE_SCALE
    height_scale: float = ROUTE_HEIGHT_SCALE
    remaining_scale: float = ROUTE_REMAINING_SCALE
    off_route_distance: float = OFF_ROUTE_DISTANCE
    off_route_height: float = OFF_ROUTE_HEIGHT
    goal_horizon: float = ROUTE_GOAL_HORIZON
    """Metres of route the goal fields look ahead at most; 0: the goal itself, however far (1.1)."""

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            low_ok = value >= 0 if name == "goal_horizon" else value > 0
            if not (isinstance(value, (int, float)) and math.isfinite(value) and low_ok and value <= 1000):
                span = "[0, 1000] (0: none)" if name == "goal_horizon" else "(0, 1000]"
                raise InputError(f"route parameter {name} is {value!r}, expected metres in {span}")

    def to_dict(self) -> dict[str, float]:
        return {k: float(v) for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, data: object, file: str | None = None) -> RouteParams:
        """From a model's ``route`` metadata; a :class:`ContractError` naming ``file`` and the field."""
        where = f"{file}: " if file else ""
        if not isinstance(data, Mapping):
            raise ContractError(f"{where}metadata route is {type(data).__name__}, expected an object")
        names = set(asdict(cls()))
        unknown = sorted(set(data) - names)
        if unknown:
            raise ContractError(
                f"{where}metadata route.{unknown[0]}: unknown field (expected {sorted(names)})"
            )
        values = {k: data[k] for k in names if k in data}
        values.setdefault("goal_horizon", 0.0)  # a contract 1.1 model: its goal fields saw the goal
        try:
            return cls(**values)
        except InputError as e:
            raise ContractError(f"{where}metadata {e}") from None


def _kind_code(kind: object, where: str) -> int:
    if isinstance(kind, str):
        if kind not in LINK_CODES:
            raise InputError(f"{where} is {kind!r}, expected one of {', '.join(LINK_KINDS)}")
        return LINK_CODES[kind]
    if (
        isinstance(kind, bool)
        or not isinstance(kind, (int, np.integer))
        or not 0 <= int(kind) < NUM_LINK_KINDS
    ):
        raise InputError(f"{where} is {kind!r}, expected a link kind code 0..{NUM_LINK_KINDS - 1} or a name")
    return int(kind)


class Route:
    """Waypoints from the start to the goal, each with the kind of link that leads to it.

    Args:
        waypoints: ``M >= 2`` points ``(x, y, z)`` (metres, z up), the start first, the goal last.
        kinds: ``M`` link kinds (codes or names of ``LINK_KINDS``); ``kinds[i]`` is the link from
            waypoint ``i - 1`` to ``i``, so ``kinds[0]`` is not used. Default: every link ``walk``.
    """

    def __init__(
        self, waypoints: Sequence[Sequence[float]] | np.ndarray, kinds: Sequence | None = None
    ) -> None:
        try:
            pts = np.array(waypoints, np.float64)
        except (TypeError, ValueError):
            raise InputError("route waypoints: expected a list of (x, y, z) numbers") from None
        if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 2:
            raise InputError(f"route waypoints have shape {pts.shape}, expected (M, 3) with M >= 2")
        bad = ~np.isfinite(pts).all(axis=1)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise InputError(f"route waypoint {i} is {tuple(pts[i].tolist())}, expected finite numbers")
        if np.abs(pts).max() > 1e6:
            raise InputError("route waypoints lie beyond 1e6 m")
        m = len(pts)
        if kinds is None:
            codes = np.zeros(m, np.int8)
        else:
            if isinstance(kinds, (str, bytes)) or not hasattr(kinds, "__iter__"):
                raise InputError(f"route kinds is {kinds!r}, expected one link kind per waypoint")
            kinds = list(kinds)
            if len(kinds) != m:
                raise InputError(
                    f"route has {m} waypoints and {len(kinds)} link kinds, expected one per waypoint"
                )
            codes = np.array([_kind_code(k, f"route link kind {i}") for i, k in enumerate(kinds)], np.int8)
        codes[0] = WALK
        self.waypoints = pts
        self.kinds = codes
        seg = pts[1:] - pts[:-1]
        seg_xy2 = (seg[:, :2] ** 2).sum(axis=1)
        seg_len = np.sqrt((seg**2).sum(axis=1))
        self.cumulative = np.concatenate([[0.0], np.cumsum(seg_len)])
        """Arc length (m) from the start to each waypoint."""
        # The next link that asks for more than walking, from each segment on: for segment j, the
        # index m >= j of the first such segment (m + 1's kind is the link), or M - 1 when none.
        action = np.isin(codes[1:], _ACTION_LINKS)
        step = codes[1:] == STEP_UP
        self._next_action = _next_index(action).tolist()
        self._next_step = _next_index(step).tolist()
        # Plain Python rows for the per-decision search: a few segments at a time, where numpy's
        # per-call cost would outweigh the arithmetic.
        self._rows = [
            (a[0], a[1], a[2], d[0], d[1], d[2], xy2)
            for a, d, xy2 in zip(pts[:-1].tolist(), seg.tolist(), seg_xy2.tolist(), strict=True)
        ]
        self._lengths = seg_len.tolist()
        self._cum = self.cumulative.tolist()
        self._pts = pts.tolist()
        self._codes = codes.tolist()

    @property
    def length(self) -> float:
        """Length (m) of the route's polyline."""
        return float(self.cumulative[-1])

    def __len__(self) -> int:
        return len(self.waypoints)

    def simplified(self, tolerance: float = 0.25) -> Route:
        """The same route with fewer waypoints: each run of ``walk`` links is string-pulled
        (Douglas-Peucker, ``tolerance`` metres in 3-D), the way a NavMesh path keeps only its corners.
        Every waypoint at the end of another kind of link is kept."""
        if (
            isinstance(tolerance, bool)
            or not isinstance(tolerance, (int, float))
            or not 0 <= tolerance <= 1e6
        ):
            raise InputError(f"route tolerance is {tolerance!r}, expected metres in [0, 1e6]")
        keep = np.zeros(len(self.waypoints), bool)
        keep[0] = keep[-1] = True
        keep[1:][self.kinds[1:] != WALK] = True
        keep[:-1][self.kinds[1:] != WALK] = True  # the start of a non-walk link too
        anchors = np.flatnonzero(keep)
        for a, b in itertools.pairwise(anchors):
            if b - a > 1:
                douglas_peucker(self.waypoints, int(a), int(b), tolerance, keep)
        return Route(self.waypoints[keep], self.kinds[keep].tolist())

    def to_dict(self) -> dict[str, list]:
        return {
            "waypoints": self.waypoints.tolist(),
            "kinds": [LINK_KINDS[int(k)] for k in self.kinds],
        }


def _next_index(flags: np.ndarray) -> np.ndarray:
    """For each i, the first j >= i where ``flags[j]``, or ``len(flags)`` when there is none."""
    n = len(flags)
    out = np.full(n + 1, n, np.int64)
    for i in range(n - 1, -1, -1):
        out[i] = i if flags[i] else out[i + 1]
    return out


def douglas_peucker(pts: np.ndarray, a: int, b: int, tol: float, keep: np.ndarray) -> None:
    """Mark in ``keep`` the points of ``pts[a:b + 1]`` a polyline within ``tol`` of it needs
    (Douglas-Peucker; the ends' flags are the caller's)."""
    stack = [(a, b)]
    while stack:
        i, j = stack.pop()
        if j - i < 2:
            continue
        p, q = pts[i], pts[j]
        d = q - p
        inner = pts[i + 1 : j]
        dd = float(d @ d)
        if dd == 0.0:
            dist = np.sqrt(((inner - p) ** 2).sum(axis=1))
        else:
            t = np.clip((inner - p) @ d / dd, 0.0, 1.0)
            dist = np.sqrt(((inner - (p + t[:, None] * d)) ** 2).sum(axis=1))
        k = int(np.argmax(dist))
        if dist[k] > tol:
            mid = i + 1 + k
            keep[mid] = True
            stack.append((i, mid))
            stack.append((mid, j))


@dataclass(frozen=True)
class RouteFeatures:
    """What the route says to an NPC at one decision (world axes, metres)."""

    segment: int
    """Index of the segment (waypoint ``segment`` to ``segment + 1``) the NPC's progress lies on."""
    progress: float
    """Metres along the route to the progress point."""
    target: tuple[float, float, float]
    """The lookahead target: ``lookahead`` metres on from the progress point, stopping at the start of
    the next link that asks for more than walking; that link's end while the NPC is on it."""
    next_kind: int
    """Kind code of the next link within ``link_horizon`` (jump up, drop or gap jump first; else a step
    up; ``walk`` when neither lies ahead)."""
    next_distance: float
    """Metres along the route from the progress point to that link's start (``link_horizon`` if none)."""
    next_end: tuple[float, float, float]
    """Where that link ends (the landing); the target when there is no such link."""
    remaining: float
    """Metres of route from the progress point to the goal."""
    off_route: bool
    """The NPC is more than ``off_route_distance`` beside the route or ``off_route_height`` above or
    below it: the host should plan a new route from where it stands."""
    goal: tuple[float, float, float] | None = None
    """The route goal the goal fields (d_t, D_t, δ_t) point at when more than ``goal_horizon`` metres
    of route remain: the point ``goal_horizon`` metres on; None when the NPC's goal is that near."""
    blocked: bool = False
    """On its route but stalled (contract 1.3): less than ``BLOCKED_PROGRESS`` metres of progress in
    ``BLOCKED_SECONDS``. The host should plan a route that avoids ``blocked_at``."""
    blocked_at: tuple[float, float, float] | None = None
    """While ``blocked``: the point of the route ``BLOCKED_AHEAD`` metres on from the progress, where
    the NPC could not go; None otherwise."""


class RouteTracker:
    """One NPC's progress along its route.

    Args:
        route: the route.
        params: lookahead and thresholds (a guided policy's ``route`` metadata).
        position: the NPC's feet, to find its progress at once (else at the first :meth:`update`).
        blocked_progress, blocked_seconds: the ``blocked`` rule: less than ``blocked_progress`` metres
            of progress in ``blocked_seconds`` while on the route (the contract's values by default).
    """

    def __init__(
        self,
        route: Route,
        params: RouteParams | None = None,
        position: Sequence[float] | None = None,
        *,
        blocked_progress: float = BLOCKED_PROGRESS,
        blocked_seconds: float = BLOCKED_SECONDS,
    ) -> None:
        for name, value in (("blocked_progress", blocked_progress), ("blocked_seconds", blocked_seconds)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value <= 1000:
                raise InputError(f"route tracker {name} is {value!r}, expected a number in (0, 1000]")
        self.route = route
        self.params = params or RouteParams()
        self.blocked_progress = float(blocked_progress)
        self.blocked_seconds = float(blocked_seconds)
        self.segment = 0
        self.progress = 0.0
        self._started = False
        self._anchor = 0.0
        """The progress the stall is timed from: it moves on only by ``blocked_progress`` at a time."""
        self.stalled = 0.0
        """Seconds since the progress last gained ``blocked_progress`` metres past the anchor."""
        if position is not None:
            self.update(position)

    def reset(self, route: Route | None = None) -> None:
        """Forget the progress (and take ``route`` when given): the next update searches the whole
        route, and the stall timer starts again."""
        if route is not None:
            self.route = route
        self.segment, self.progress, self._started = 0, 0.0, False
        self._anchor, self.stalled = 0.0, 0.0

    def update(self, position: Sequence[float], elapsed: float = 0.0) -> RouteFeatures:
        """Move the progress to where the feet at ``position`` are and return the features.

        ``elapsed``: seconds since the previous update (a host's decision interval), which the
        ``blocked`` rule times; 0 never blocks."""
        try:
            x, y, z = (float(v) for v in position)
        except (TypeError, ValueError):
            raise InputError(f"route tracker position is {position!r}, expected (x, y, z)") from None
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            raise InputError(f"route tracker position is {position!r}, expected finite (x, y, z)")
        if isinstance(elapsed, bool) or not isinstance(elapsed, (int, float)) or not 0 <= elapsed <= 1000:
            raise InputError(f"route tracker elapsed is {elapsed!r}, expected seconds in [0, 1000]")
        fresh = not self._started
        p = (x, y, z)
        r = self.route
        nseg = len(r._rows)
        if self._started:
            lo = bisect.bisect_right(r._cum, self.progress - _BEHIND) - 1
            hi = bisect.bisect_left(r._cum, self.progress + _AHEAD)
            lo, hi = max(lo, 0), min(max(hi, lo + 1), nseg)
            j, t, dh, dv, cost = _nearest(r, p, lo, hi)
            if cost > self.params.off_route_distance:
                j, t, dh, dv, cost = _nearest(r, p, 0, nseg)
        else:
            j, t, dh, dv, cost = _nearest(r, p, 0, nseg)
            self._started = True
        self.segment = j
        self.progress = r._cum[j] + t * r._lengths[j]
        off = dh > self.params.off_route_distance or abs(dv) > self.params.off_route_height
        return self._features(off, self._stall(fresh, off, float(elapsed)))

    def _stall(self, fresh: bool, off: bool, elapsed: float) -> bool:
        """Time the progress; whether the NPC is blocked (on its route, stalled ``blocked_seconds``)."""
        if fresh or off or self.progress >= self._anchor + self.blocked_progress:
            self._anchor, self.stalled = self.progress, 0.0  # off the route, the host plans anyway
            return False
        self.stalled += elapsed
        return self.stalled >= self.blocked_seconds - 1e-9

    def _features(self, off: bool, blocked: bool = False) -> RouteFeatures:
        r, par, j, s = self.route, self.params, self.segment, self.progress
        pts, cum, kinds = r._pts, r._cum, r._codes
        last = len(pts) - 1
        if kinds[j + 1] in _ACTION_LINKS:  # on a jump or a drop: head for its end
            target = pts[j + 1]
        else:
            m = r._next_action[j]  # the first action segment from j on
            stop = cum[m] if m < last else cum[last]
            target = _point_at(r, min(s + par.lookahead, stop))
        m = r._next_action[j]
        if m >= last or cum[m] - s > par.link_horizon:
            m = r._next_step[j]
            if m >= last or cum[m] - s > par.link_horizon:
                m = -1
        if m >= 0:
            kind, dist, end = kinds[m + 1], max(cum[m] - s, 0.0), pts[m + 1]
        else:
            kind, dist, end = WALK, par.link_horizon, target
        remaining = max(cum[last] - s, 0.0)
        goal = None
        if 0 < par.goal_horizon < remaining:
            g = _point_at(r, s + par.goal_horizon)
            goal = (g[0], g[1], g[2])
        return RouteFeatures(
            segment=j,
            progress=s,
            target=(target[0], target[1], target[2]),
            next_kind=kind,
            next_distance=dist,
            next_end=(end[0], end[1], end[2]),
            remaining=remaining,
            off_route=bool(off),
            goal=goal,
            blocked=blocked,
            blocked_at=tuple(_point_at(r, s + BLOCKED_AHEAD)) if blocked else None,  # type: ignore[arg-type]
        )


def _nearest(
    r: Route, p: tuple[float, float, float], lo: int, hi: int
) -> tuple[int, float, float, float, float]:
    """The segment in [lo, hi) nearest to ``p``: index, parameter, horizontal and vertical offsets, cost.

    The cost is the horizontal distance plus twice the height difference beyond ``_HEIGHT_SLACK``, so a
    segment on the floor above or below does not win; ties go to the segment farther along."""
    px, py, pz = p
    best = (lo, 0.0, math.inf, 0.0, math.inf)
    best_cost = math.inf
    rows = r._rows
    for k in range(lo, hi):
        ax, ay, az, dx, dy, dz, xy2 = rows[k]
        t = ((px - ax) * dx + (py - ay) * dy) / xy2 if xy2 > 1e-12 else 0.0
        t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
        dh = math.hypot(px - (ax + t * dx), py - (ay + t * dy))
        dv = pz - (az + t * dz)
        cost = dh + 2.0 * max(abs(dv) - _HEIGHT_SLACK, 0.0)
        if cost <= best_cost + 1e-9:
            best = (k, t, dh, dv, cost)
            best_cost = min(best_cost, cost)
    return best


def _point_at(r: Route, s: float) -> list[float]:
    """The point ``s`` metres along the route (clamped to its ends)."""
    cum = r._cum
    if s <= 0.0:
        return r._pts[0]
    if s >= cum[-1]:
        return r._pts[-1]
    j = min(bisect.bisect_right(cum, s) - 1, len(cum) - 2)
    length = r._lengths[j]
    t = (s - cum[j]) / length if length > 0 else 0.0
    ax, ay, az, dx, dy, dz, _ = r._rows[j]
    return [ax + t * dx, ay + t * dy, az + t * dz]


def route_frame(
    features: RouteFeatures,
    position: Sequence[float],
    yaw: float,
    params: RouteParams | None = None,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """The route fields of one linear frame (``contract.ROUTE_FIELDS``, spec/observation.md), float32.

    Directions are in the NPC's frame: ``(forward, left, up)`` components, so the policy reads "the
    target is to my left" without rotating world vectors.
    """
    par = params or RouteParams()
    px, py, pz = (float(v) for v in position)
    c, s = math.cos(yaw), math.sin(yaw)
    f = np.zeros(_ROUTE_SIZE, np.float32) if out is None else out
    tx, ty, tz = features.target
    dx, dy, dz = tx - px, ty - py, tz - pz
    dist = math.sqrt(dx * dx + dy * dy + dz * dz)
    if dist > 1e-9:
        f[0] = (c * dx + s * dy) / dist
        f[1] = (-s * dx + c * dy) / dist
        f[2] = dz / dist
    else:
        f[0] = f[1] = f[2] = 0.0
    f[3] = min(math.hypot(dx, dy) / par.distance_scale, 1.0)
    f[4] = min(max(dz / par.height_scale, -1.0), 1.0)
    f[5 : 5 + NUM_LINK_KINDS] = 0.0
    f[5 + features.next_kind] = 1.0
    i = 5 + NUM_LINK_KINDS
    f[i] = min(features.next_distance / par.link_horizon, 1.0)
    ex, ey = features.next_end[0] - px, features.next_end[1] - py
    reach = math.hypot(ex, ey)
    if reach > 1e-9:
        f[i + 1] = (c * ex + s * ey) / reach
        f[i + 2] = (-s * ex + c * ey) / reach
    else:
        f[i + 1] = f[i + 2] = 0.0
    f[i + 3] = min(reach / par.distance_scale, 1.0)
    remaining = features.remaining if par.goal_horizon <= 0 else min(features.remaining, par.goal_horizon)
    f[i + 4] = min(remaining / par.remaining_scale, 1.0)
    f[i + 5] = 1.0 if features.off_route else 0.0
    return f
