"""The observation of ``spec/observation.md``: linear sensor frames, visual frames and the frame stack.

One implementation: the reference simulation builds its observations with it, and so does the
runtime on a host, so a policy sees the same numbers in training and in play. numpy only.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, TypeGuard

import numpy as np

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

from npc_sdk.errors import InputError
from npc_sdk.runtime.contract import (
    DISTANCE_SCALE,
    HEIGHT_SCALE,
    IMAGE_SIZE,
    NUM_COMMANDS,
    OBJECT_CODES,
    REWARD_CLIP,
    linear_size,
)

__all__ = [
    "CODE_VALUES",
    "BatchFrameStack",
    "FrameStack",
    "linear_frame",
    "linear_frames",
    "npc_frame",
    "visual_frame",
    "visual_frames",
]

CODE_VALUES = np.array([o.value for o in OBJECT_CODES], np.float32)
"""Normalised image value of each object code (``code / 8``)."""


def linear_frame(
    position: Sequence[float],
    goal: Sequence[float],
    yaw: float,
    grounded: bool,
    height: float,
    touch_wall: bool,
    touch_goal: bool,
    previous_command: int | None,
    reward: float,
    *,
    animation_status: bool = True,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """One frame L_t of the linear sensor, float32, in the order of ``spec/observation.md``.

    Args:
        position: the agent's feet (x, y, z) in metres.
        goal: the goal's base point (x, y, z).
        yaw: heading (rad) around +z from +x.
        grounded, height: the animation status S_t = (g_t, h_t); dropped when ``animation_status``
            is False (VAR1).
        touch_wall, touch_goal: T_t = (T_w, T_g).
        previous_command: a_{t-1}, a code 0..5, or None at episode start (all zeros).
        reward: r_t, the reward of the previous decision (clipped to +-REWARD_CLIP).
        out: an optional float32 array of size F to write into.
    """
    px, py, pz = (float(v) for v in position)
    gx, gy, gz = (float(v) for v in goal)
    values = (px, py, pz, gx, gy, gz, float(yaw), float(height), float(reward))
    if not all(math.isfinite(v) for v in values):
        raise InputError(
            "linear sensor input is not finite: "
            f"position={tuple(position)}, goal={tuple(goal)}, yaw={yaw}, height={height}, reward={reward}"
        )
    if previous_command is not None and not 0 <= previous_command < NUM_COMMANDS:
        raise InputError(f"previous command {previous_command} out of range [0, {NUM_COMMANDS - 1}]")
    size = linear_size(animation_status)
    f = np.zeros(size, np.float32) if out is None else out
    if f.shape != (size,):
        raise InputError(f"linear frame buffer has shape {f.shape}, expected ({size},)")
    dx, dy, dz = gx - px, gy - py, gz - pz
    dist = math.sqrt(dx * dx + dy * dy + dz * dz)
    if dist > 0.0:
        dx, dy, dz = dx / dist, dy / dist, dz / dist
    else:
        dx = dy = dz = 0.0
    fx, fy = math.cos(yaw), math.sin(yaw)
    f[0], f[1], f[2] = dx, dy, dz
    f[3] = min(dist / DISTANCE_SCALE, 1.0)
    f[4], f[5], f[6] = fx, fy, 0.0
    f[7] = fx * dx + fy * dy
    i = 8
    if animation_status:
        f[8] = 1.0 if grounded else 0.0
        f[9] = min(max(height / HEIGHT_SCALE, 0.0), 1.0)
        i = 10
    f[i] = 1.0 if touch_wall else 0.0
    f[i + 1] = 1.0 if touch_goal else 0.0
    f[i + 2 : i + 2 + NUM_COMMANDS] = 0.0
    if previous_command is not None:
        f[i + 2 + previous_command] = 1.0
    f[i + 2 + NUM_COMMANDS] = min(max(reward, -REWARD_CLIP), REWARD_CLIP)
    return f


def npc_frame(
    out: np.ndarray,
    position: Sequence[float],
    goal: Sequence[float],
    yaw: float,
    grounded: bool,
    touch_wall: bool,
    touch_goal: bool,
    previous: int | None,
    reward: float,
    *,
    animation_status: bool,
    paper_size: int,
    route=None,
    route_params=None,
) -> np.ndarray:
    """One NPC's newest linear frame into ``out``: the paper's fields (:func:`linear_frame`, its height
    the feet's), then for a route-guided policy its route's (``route``: the tracker's
    ``RouteFeatures``, :func:`~npc_sdk.runtime.route.route_frame`). The one builder of a single NPC's
    frame: ``NpcGroup``'s decisions and the reference sim's ``NavEnv`` both write through it."""
    linear_frame(
        position, goal, yaw, grounded, position[2], touch_wall, touch_goal, previous, reward,
        animation_status=animation_status, out=out[:paper_size],
    )  # fmt: skip
    if route is not None:
        from npc_sdk.runtime.route import route_frame

        route_frame(route, position, yaw, route_params, out=out[paper_size:])
    return out


def linear_frames(
    positions: np.ndarray,
    goals: np.ndarray,
    yaw: ArrayLike,
    grounded: ArrayLike,
    touch_wall: ArrayLike,
    touch_goal: ArrayLike,
    previous_command: ArrayLike,
    reward: ArrayLike,
    *,
    animation_status: bool = True,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """The linear frames of N agents at once ([N, F] float32): :func:`linear_frame` row by row.

    ``positions`` and ``goals`` are [N, 3]; the height h_t is the position's z. ``previous_command``
    holds codes 0..5, or -1 at episode start. The same numbers as :func:`linear_frame`, in one numpy
    pass (the runtime's decision frame builds every NPC's frame this way).
    """
    p = np.asarray(positions, np.float64)
    g = np.asarray(goals, np.float64)
    n = p.shape[0]
    yaw = np.asarray(yaw, np.float64)
    reward = np.asarray(reward, np.float64)
    prev = np.asarray(previous_command, np.int64)
    if (
        p.shape != (n, 3)
        or g.shape != (n, 3)
        or yaw.shape != (n,)
        or reward.shape != (n,)
        or prev.shape != (n,)
    ):
        raise InputError(
            f"linear_frames: positions {p.shape}, goals {g.shape}, yaw {yaw.shape}, reward {reward.shape}, "
            f"previous_command {prev.shape}: expected [N, 3], [N, 3], [N], [N], [N]"
        )
    bad = ~(np.isfinite(p).all(1) & np.isfinite(g).all(1) & np.isfinite(yaw) & np.isfinite(reward))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InputError(
            f"linear sensor input of agent row {i} is not finite: position={tuple(p[i])}, "
            f"goal={tuple(g[i])}, yaw={yaw[i]}, reward={reward[i]}"
        )
    if ((prev < -1) | (prev >= NUM_COMMANDS)).any():
        raise InputError(f"previous commands {prev.tolist()}: expected -1 (none) or 0..{NUM_COMMANDS - 1}")
    size = linear_size(animation_status)
    f = np.zeros((n, size), np.float32) if out is None else out
    if f.shape != (n, size):
        raise InputError(f"linear frames buffer has shape {f.shape}, expected ({n}, {size})")
    d = g - p
    dist = np.sqrt((d * d).sum(1))
    with np.errstate(invalid="ignore", divide="ignore"):
        unit = np.where(dist[:, None] > 0.0, d / dist[:, None], 0.0)
    # math.cos/sin, as linear_frame uses: numpy's vectorised ones may differ in the last bit, and the
    # runtime must see exactly the numbers the policy saw in training.
    fx = np.fromiter(map(math.cos, yaw.tolist()), np.float64, n)
    fy = np.fromiter(map(math.sin, yaw.tolist()), np.float64, n)
    f[:, 0:3] = unit
    f[:, 3] = np.minimum(dist / DISTANCE_SCALE, 1.0)
    f[:, 4] = fx
    f[:, 5] = fy
    f[:, 6] = 0.0
    f[:, 7] = fx * unit[:, 0] + fy * unit[:, 1]
    i = 8
    if animation_status:
        f[:, 8] = np.asarray(grounded, np.float32)
        f[:, 9] = np.clip(p[:, 2] / HEIGHT_SCALE, 0.0, 1.0)
        i = 10
    f[:, i] = np.asarray(touch_wall, np.float32)
    f[:, i + 1] = np.asarray(touch_goal, np.float32)
    f[:, i + 2 : i + 2 + NUM_COMMANDS] = 0.0
    rows = np.flatnonzero(prev >= 0)
    f[rows, i + 2 + prev[rows]] = 1.0
    f[:, i + 2 + NUM_COMMANDS] = np.clip(reward, -REWARD_CLIP, REWARD_CLIP)
    return f


def visual_frame(codes: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """One frame I_t: object codes (IMAGE_SIZE x IMAGE_SIZE integers 0..8) to their float32 values."""
    codes = np.asarray(codes)
    if codes.shape != (IMAGE_SIZE, IMAGE_SIZE):
        raise InputError(f"visual sensor has shape {codes.shape}, expected ({IMAGE_SIZE}, {IMAGE_SIZE})")
    return visual_frames(codes[None], None if out is None else out[None])[0]


def visual_frames(codes: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """N frames at once: [N, IMAGE_SIZE, IMAGE_SIZE] integer object codes to their float32 values.

    A code's value is ``code / (number of codes - 1)`` (``CODE_VALUES``), computed by one float32
    division (exact: the divisor is 8): 3x faster than a table lookup, which first widens every code
    to an index, or a float64 division.
    """
    codes = np.asarray(codes)
    if codes.ndim != 3 or codes.shape[1:] != (IMAGE_SIZE, IMAGE_SIZE):
        raise InputError(f"visual sensors have shape {codes.shape}, expected (N, {IMAGE_SIZE}, {IMAGE_SIZE})")
    if codes.dtype.kind not in "iu":
        raise InputError(f"visual sensor has dtype {codes.dtype}, expected integer object codes")
    if codes.size and (int(codes.min()) < 0 or int(codes.max()) >= len(CODE_VALUES)):
        raise InputError(f"visual sensor holds codes outside [0, {len(CODE_VALUES) - 1}]")
    if out is None:
        out = np.empty(codes.shape, np.float32)
    return np.divide(codes, np.float32(len(CODE_VALUES) - 1), out=out)


class BatchFrameStack:
    """The last ``frames`` visual and linear frames of many agents, oldest first, in one array each.

    Rows are agents. A reset fills every slot of a row with its first frame (padding by repetition);
    a push shifts the rows' frames one slot towards the oldest and writes the newest last.

    ``visual`` and ``linear`` are attributes to read afresh after each shift or commit: the leading
    rows (``slice(0, n)``, what a batched decision does) are staged in a second pair of arrays and
    swapped in (:meth:`staged`, :meth:`commit`).
    """

    def __init__(
        self, frames: int, animation_status: bool = True, capacity: int = 1, route: bool = False
    ) -> None:
        if frames < 1:
            raise InputError(f"frame stack of {frames} frames, expected at least 1")
        self.frames = frames
        self.animation_status = animation_status
        self.route = route
        self.linear_size = linear_size(animation_status, route)
        self.visual = np.zeros((capacity, frames, IMAGE_SIZE, IMAGE_SIZE), np.float32)
        self.linear = np.zeros((capacity, frames, self.linear_size), np.float32)
        self._spare = (np.zeros_like(self.visual), np.zeros_like(self.linear))

    @property
    def capacity(self) -> int:
        return self.visual.shape[0]

    def grow(self, capacity: int) -> None:
        """Make room for at least ``capacity`` rows, keeping the existing ones."""
        if capacity <= self.capacity:
            return
        extra = capacity - self.capacity
        self.visual = np.concatenate([self.visual, np.zeros((extra, *self.visual.shape[1:]), np.float32)])
        self.linear = np.concatenate([self.linear, np.zeros((extra, *self.linear.shape[1:]), np.float32)])
        self._spare = (np.zeros_like(self.visual), np.zeros_like(self.linear))

    def reset(self, row: int, visual: np.ndarray, linear: np.ndarray) -> None:
        """Start row ``row``'s episode: every slot holds its first frame."""
        self.visual[row] = visual
        self.linear[row] = linear

    def push(self, rows: slice | np.ndarray, visual: np.ndarray, linear: np.ndarray) -> None:
        """Append the newest frame of each row in ``rows`` ([k, 30, 30] and [k, F]), dropping the oldest."""
        self.shift(rows)
        self.visual[rows, -1] = visual
        self.linear[rows, -1] = linear

    def shift(self, rows: slice | np.ndarray) -> None:
        """Move the rows' frames one slot towards the oldest; the newest slot is then to be written."""
        self.commit(rows, *self.staged(rows))

    def staged(self, rows: slice | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The rows' stacks with their frames moved one slot towards the oldest, the newest slot to
        be written, and the stack itself unchanged until :meth:`commit`: a decision builds its
        inputs here and keeps them only once the model has answered. The leading rows
        (``slice(0, n)``, what a batched decision does) are staged in the spare pair of arrays (one
        non-overlapping copy, 4x faster than shifting in place, which numpy does slot by slot);
        other rows in new arrays."""
        if self._leading(rows):
            n = min(self.capacity if rows.stop is None else rows.stop, self.capacity)
            visual, linear = self._spare[0][:n], self._spare[1][:n]
        else:
            count = len(range(self.capacity)[rows]) if isinstance(rows, slice) else len(rows)
            visual = np.empty((count, *self.visual.shape[1:]), np.float32)
            linear = np.empty((count, *self.linear.shape[1:]), np.float32)
        visual[:, :-1] = self.visual[rows, 1:]
        linear[:, :-1] = self.linear[rows, 1:]
        return visual, linear

    def commit(self, rows: slice | np.ndarray, visual: np.ndarray, linear: np.ndarray) -> None:
        """Keep the rows' stacks that :meth:`staged` gave (their newest slots written since)."""
        if self._leading(rows):  # the spare arrays hold them: swap them in, the other rows kept
            n = len(visual)
            spare_visual, spare_linear = self._spare
            spare_visual[n:] = self.visual[n:]
            spare_linear[n:] = self.linear[n:]
            self._spare = (self.visual, self.linear)
            self.visual, self.linear = spare_visual, spare_linear
        else:
            self.visual[rows] = visual
            self.linear[rows] = linear

    @staticmethod
    def _leading(rows: slice | np.ndarray) -> TypeGuard[slice]:
        return isinstance(rows, slice) and rows.start in (None, 0) and rows.step in (None, 1)

    def move(self, src: int, dst: int) -> None:
        """Copy row ``src`` onto row ``dst`` (to keep rows packed when an agent leaves)."""
        self.visual[dst] = self.visual[src]
        self.linear[dst] = self.linear[src]


class FrameStack:
    """The frame stack of one agent: a :class:`BatchFrameStack` of one row.

    Args:
        frames: T (4 for the feed-forward presets, 8 for the LSTM presets).
        animation_status: whether L_t includes S_t (False for VAR1).
        route: whether each frame carries the route fields after L_t (route-guided presets).
    """

    def __init__(self, frames: int, animation_status: bool = True, route: bool = False) -> None:
        self._batch = BatchFrameStack(frames, animation_status, capacity=1, route=route)
        self.frames = frames
        self.animation_status = animation_status
        self.linear_size = self._batch.linear_size

    @property
    def visual(self) -> np.ndarray:
        return self._batch.visual[0]

    @property
    def linear(self) -> np.ndarray:
        return self._batch.linear[0]

    def reset(self, visual: np.ndarray, linear: np.ndarray) -> None:
        """Start an episode: every slot holds the first frame."""
        self._batch.reset(0, visual, linear)

    def push(self, visual: np.ndarray, linear: np.ndarray) -> None:
        """Append the newest frame, dropping the oldest."""
        self._batch.push(slice(0, 1), visual[None], linear[None])

    def observation(self) -> dict[str, np.ndarray]:
        """``{"visual": (T, 30, 30), "linear": (T * F,)}``, float32 copies."""
        return {"visual": self.visual.copy(), "linear": self.linear.reshape(-1).copy()}
