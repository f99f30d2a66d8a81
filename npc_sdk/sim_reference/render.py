"""Pictures of the reference world: the agent's view, and top-down maps with episode overlays (Fig. 11)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from npc_sdk.plotting import _save, pyplot
from npc_sdk.runtime.contract import OBJECT_CODES
from npc_sdk.sim_reference.scene import Scene
from npc_sdk.sim_reference.world import Heightfield, Obstacle

__all__ = ["PALETTE", "fit_view", "render_scene", "view_rgb"]

PALETTE = np.array(
    [
        (135, 190, 235),  # none: sky
        (150, 150, 140),  # ground
        (120, 70, 50),  # wall
        (200, 180, 150),  # building
        (230, 160, 60),  # ramp
        (170, 110, 200),  # stairs
        (90, 140, 200),  # platform
        (220, 60, 60),  # obstacle
        (60, 200, 90),  # goal
    ],
    np.uint8,
)
assert len(PALETTE) == len(OBJECT_CODES)


def view_rgb(codes: np.ndarray, scale: int = 8) -> np.ndarray:
    """The visual sensor's codes as an RGB image, each pixel ``scale`` x ``scale``."""
    img = PALETTE[np.asarray(codes)]
    return np.repeat(np.repeat(img, scale, axis=0), scale, axis=1)


def fit_view(trajectories: Sequence[dict], pad: float = 8.0) -> tuple[float, float, float, float]:
    """A square view (x0, y0, x1, y1) around the trajectories' points and goals, ``pad`` metres wider."""
    xs = [p[0] for tr in trajectories for p in tr["points"]] + [tr["goal"][0] for tr in trajectories]
    ys = [p[1] for tr in trajectories for p in tr["points"]] + [tr["goal"][1] for tr in trajectories]
    half = max(max(xs) - min(xs), max(ys) - min(ys)) / 2 + pad
    cx, cy = (max(xs) + min(xs)) / 2, (max(ys) + min(ys)) / 2
    return cx - half, cy - half, cx + half, cy + half


def _top_surface(hf: Heightfield) -> tuple[np.ndarray, np.ndarray]:
    count = np.asarray(hf.count)
    layer = np.arange(hf.layers)[:, None, None]
    used = layer < count[None]
    top = np.where(used, hf.top, 0.0).max(axis=0)
    idx = np.maximum(count.astype(int) - 1, 0)
    code = np.take_along_axis(np.asarray(hf.code), idx[None], 0)[0]
    code = np.where(count > 0, code, 1)
    return top, code


def render_scene(
    scene: Scene,
    hf: Heightfield,
    path: str | Path,
    *,
    trajectories: Sequence[dict] = (),
    title: str | None = None,
    view: tuple[float, float, float, float] | None = None,
) -> Path:
    """Write a top-down PNG: heights as colours, hatched object types, and episode overlays.

    Each trajectory is ``{"points": [(x, y, z, command, grounded), ...], "goal": (x, y, z),
    "obstacles": [Obstacle, ...]}``: red where the agent walked, blue where it was in the air (a
    jump), the goal in green, as in Fig. 11. ``view`` crops to (x0, y0, x1, y1).
    """
    plt = pyplot()
    top, code = _top_surface(hf)
    fig, ax = plt.subplots(figsize=(9, 8))
    extent = (0, hf.nx * hf.cell, 0, hf.ny * hf.cell)
    from matplotlib.colors import PowerNorm

    norm = PowerNorm(0.45, vmin=0.0, vmax=max(scene.height, 1.0))  # low roofs and steps stay visible
    im = ax.imshow(top, origin="lower", extent=extent, cmap="viridis", norm=norm)
    fig.colorbar(im, ax=ax, label="top surface height (m)", shrink=0.8)
    from npc_sdk.runtime.contract import OBJECT_CODE_BY_NAME as C

    for name, colour in (("wall", "black"), ("ramp", "orange"), ("stairs", "magenta")):
        mask = (code == C[name]).astype(float)
        if mask.any():
            ax.contour(mask, levels=[0.5], colors=[colour], linewidths=0.6, origin="lower", extent=extent)
    for k, tr in enumerate(trajectories):
        pts = np.asarray([p[:3] for p in tr["points"]], float)
        grounded = [bool(p[4]) for p in tr["points"]]
        for i in range(1, len(pts)):
            colour = "red" if grounded[i] and grounded[i - 1] else "blue"
            ax.plot(pts[i - 1 : i + 1, 0], pts[i - 1 : i + 1, 1], color=colour, lw=1.6)
        ax.plot(*pts[0, :2], "o", color="white", mec="black", ms=6, label="start" if k == 0 else None)
        gx, gy, _ = tr["goal"]
        ax.add_patch(
            plt.Circle((gx, gy), 0.5, color="limegreen", ec="black", label="goal" if k == 0 else None)
        )
        ax.plot(gx, gy, "*", color="limegreen", mec="black", ms=13)  # visible at any zoom
        for o in tr.get("obstacles", ()):
            assert isinstance(o, Obstacle)
            ax.add_patch(plt.Rectangle((o.x0, o.y0), o.x1 - o.x0, o.y1 - o.y0, color="crimson", alpha=0.8))
    if view is not None:
        ax.set_xlim(view[0], view[2])
        ax.set_ylim(view[1], view[3])
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title or f"{scene.name}: {scene.width:g} x {scene.depth:g} x {scene.height:g} m")
    if trajectories:
        from matplotlib.lines import Line2D

        handles = [
            Line2D([], [], color="red", label="walking"),
            Line2D([], [], color="blue", label="jump / fall"),
            Line2D([], [], marker="o", ls="", color="limegreen", label="goal"),
        ]
        ax.legend(handles=handles, loc="upper right", fontsize=8)
    fig.tight_layout()
    out = _save(fig, path)
    plt.close(fig)
    return out
