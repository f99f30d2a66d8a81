"""Pictures of the reference world: the agent's view, and top-down maps with episode overlays (Fig. 11)."""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from npc_sdk.plotting import pyplot, save_figure
from npc_sdk.runtime.contract import OBJECT_CODES
from npc_sdk.sim_reference.scene import Scene
from npc_sdk.sim_reference.world import Heightfield, Obstacle

__all__ = ["PALETTE", "fit_view", "render_floors", "render_scene", "render_trips", "view_rgb"]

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


def draw_map(fig, ax, scene: Scene, hf: Heightfield, colorbar: bool = True, surface=None):
    """Draw the scene on ``ax``: heights as colours (a power scale, so low roofs and steps stay
    visible) and outlines of walls, ramps and stairs; with ``colorbar``, its bar beside ``ax``.
    ``surface`` is ``_top_surface(hf)`` when the caller has it (a picture of several panels)."""
    from matplotlib.colors import PowerNorm

    from npc_sdk.runtime.contract import OBJECT_CODE_BY_NAME as C

    top, code = surface if surface is not None else _top_surface(hf)
    extent = (0, hf.nx * hf.cell, 0, hf.ny * hf.cell)
    norm = PowerNorm(0.45, vmin=0.0, vmax=max(scene.height, 1.0))
    im = ax.imshow(top, origin="lower", extent=extent, cmap="viridis", norm=norm)
    if colorbar:
        fig.colorbar(im, ax=ax, label=HEIGHT_LABEL, shrink=0.8)
    outlined = _outlined(code)
    for name, colour in OUTLINES:
        if name in outlined:
            mask = (code == C[name]).astype(float)
            ax.contour(mask, levels=[0.5], colors=[colour], linewidths=0.6, origin="lower", extent=extent)
    return im


HEIGHT_LABEL = "top surface height (m, power scale 0.45)"
OUTLINES = (("wall", "black"), ("ramp", "orange"), ("stairs", "magenta"))


def _outlined(code: np.ndarray) -> set[str]:
    """The object kinds :func:`draw_map` outlines on a top surface's codes (those present there)."""
    from npc_sdk.runtime.contract import OBJECT_CODE_BY_NAME as C

    return {name for name, _ in OUTLINES if (code == C[name]).any()}


def _route_effects():
    from matplotlib import patheffects

    return [patheffects.Stroke(linewidth=2.4, foreground="black", alpha=0.6), patheffects.Normal()]


def _draw_trajectory(plt, ax, tr: dict, label: str | None = None) -> None:
    """One episode: its route (dashed), the walk (red) and jumps (blue), start, goal and boxes."""
    for later in tr.get("replanned") or ():  # routes planned again on off_route or blocked, as a host does
        route = np.asarray(later, float)
        ax.plot(route[:, 0], route[:, 1], ls=":", color="cyan", lw=0.9, alpha=0.7)
    if tr.get("route") is not None:
        route = np.asarray(tr["route"], float)
        ax.plot(
            route[:, 0], route[:, 1], ls="--", color="white", lw=1.2, alpha=0.9, path_effects=_route_effects()
        )
    pts = np.asarray([p[:3] for p in tr["points"]], float)
    grounded = [bool(p[4]) for p in tr["points"]]
    for i in range(1, len(pts)):
        colour = "red" if grounded[i] and grounded[i - 1] else "blue"
        ax.plot(pts[i - 1 : i + 1, 0], pts[i - 1 : i + 1, 1], color=colour, lw=1.6)
    ax.plot(*pts[0, :2], "o", color="white", mec="black", ms=6)
    if label:
        ax.annotate(label, pts[0, :2], xytext=(6, 6), textcoords="offset points", fontsize=9,
                    color="black", bbox={"boxstyle": "round", "fc": "white", "alpha": 0.85})  # fmt: skip
    gx, gy, _ = tr["goal"]
    ax.add_patch(plt.Circle((gx, gy), 0.5, color="limegreen", ec="black"))
    ax.plot(gx, gy, "*", color="limegreen", mec="black", ms=13)  # visible at any zoom
    for o in tr.get("obstacles", ()):
        assert isinstance(o, Obstacle)
        ax.add_patch(plt.Rectangle((o.x0, o.y0), o.x1 - o.x0, o.y1 - o.y0, color="crimson", alpha=0.8))


def _legend_handles(trajectories: Sequence[dict], outlined: set[str]):
    """Legend entries for what the picture shows: a jump only if one happened, props only if placed,
    the outlines of the ``outlined`` kinds (:func:`_outlined`), the routes if any were given."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    walked = flew = False
    for tr in trajectories:
        grounded = [bool(p[4]) for p in tr["points"]]
        pairs = [a and b for a, b in itertools.pairwise(grounded)]
        walked, flew = walked or any(pairs), flew or not all(pairs)
    handles: list[Line2D | Patch] = []
    if any(tr.get("route") is not None for tr in trajectories):
        handles.append(
            Line2D(
                [],
                [],
                color="white",
                ls="--",
                path_effects=_route_effects(),
                label="route (baked before the props)",
            )
        )
    if any(tr.get("replanned") for tr in trajectories):
        handles.append(
            Line2D([], [], color="cyan", ls=":", label="route planned again (off_route or blocked)")
        )
    if walked:
        handles.append(Line2D([], [], color="red", label="walking"))
    if flew:
        handles.append(Line2D([], [], color="blue", label="jump / fall"))
    handles.append(Line2D([], [], marker="o", ls="", color="white", mec="black", label="start"))
    handles.append(Line2D([], [], marker="*", ls="", color="limegreen", mec="black", ms=11, label="goal"))
    if any(tr.get("obstacles") for tr in trajectories):
        handles.append(Patch(color="crimson", alpha=0.8, label="obstacle / prop"))
    handles += [
        Line2D([], [], color=colour, lw=0.8, label=f"{name} outline")
        for name, colour in OUTLINES
        if name in outlined
    ]
    return handles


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
    "obstacles": [Obstacle, ...]}`` and optionally ``"route": [(x, y, z), ...]``: red where the agent
    walked, blue where it was in the air (a jump), the goal in green, as in Fig. 11, the route dashed.
    ``view`` crops to (x0, y0, x1, y1).
    """
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(10, 8))
    surface = _top_surface(hf)
    draw_map(fig, ax, scene, hf, surface=surface)
    for tr in trajectories:
        _draw_trajectory(plt, ax, tr)
    if view is not None:
        ax.set_xlim(view[0], view[2])
        ax.set_ylim(view[1], view[3])
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title or f"{scene.name}: {scene.width:g} x {scene.depth:g} x {scene.height:g} m")
    if trajectories:
        ax.legend(
            handles=_legend_handles(trajectories, _outlined(surface[1])),
            loc="upper left",
            bbox_to_anchor=(1.25, 1.0),
            fontsize=8,
        )
    fig.tight_layout()
    out = save_figure(fig, path)
    plt.close(fig)
    return out


def render_floors(scene: Scene, graph, path: str | Path, *, title: str | None = None) -> Path:
    """Write a PNG of a layered level in three panels: the top surface (heights and outlines, as
    :func:`render_scene`); the ground floor (where the body can stand on the ground, by the object
    code of what stands there otherwise); the floors above it (the lowest walkable surface over the
    ground per cell, by height), so floors under floors show. ``graph`` is the scene's ``WalkGraph``."""
    from matplotlib.colors import ListedColormap

    plt = pyplot()
    hf = graph.world.heightfield
    extent = (0, hf.nx * hf.cell, 0, hf.ny * hf.cell)
    fig, axes = plt.subplots(1, 3, figsize=(18, 6.2))
    surface = _top_surface(hf)
    draw_map(fig, axes[0], scene, hf, colorbar=False, surface=surface)
    axes[0].set_title("top surface (height, outlines of walls, ramps, stairs)")
    code = surface[1]
    ground = ~np.isnan(graph.heights[0])
    shown = np.where(ground, 1, code).astype(int)  # walkable ground as code 1, else what stands there
    axes[1].imshow(PALETTE[shown], origin="lower", extent=extent, interpolation="nearest")
    axes[1].set_title("ground floor: walkable ground (grey), else the object's code colour")
    upper = np.where(np.isnan(graph.heights[1:]), np.inf, graph.heights[1:])
    upper = np.where(upper > 0.3, upper, np.inf).min(axis=0)
    masked = np.ma.masked_invalid(np.where(np.isfinite(upper), upper, np.nan))
    axes[2].imshow(np.zeros(upper.shape), origin="lower", extent=extent, cmap=ListedColormap(["#f2f2f2"]))
    top = max(float(masked.max()) if masked.count() else 1.0, 1.0)
    im = axes[2].imshow(
        masked, origin="lower", extent=extent, cmap="plasma", vmin=0.0, vmax=top, interpolation="nearest"
    )
    fig.colorbar(im, ax=axes[2], label="height of the lowest floor above the ground (m)", shrink=0.8)
    axes[2].set_title("floors above the ground: walkable surfaces over 0.3 m")
    for ax in axes:
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_aspect("equal")
    fig.suptitle(title or f"{scene.name}: {scene.width:g} x {scene.depth:g} x {scene.height:g} m")
    fig.tight_layout()
    out = save_figure(fig, path)
    plt.close(fig)
    return out


def render_trips(
    scene: Scene,
    hf: Heightfield,
    path: str | Path,
    trips: Sequence[dict],
    *,
    title: str | None = None,
    pad: float = 6.0,
) -> Path:
    """Write one panel per trip, each zoomed on its own route and walk: a labelled NPC, whether and
    when it reached its goal, the route it was given and the props on it.

    Each trip is a trajectory as :func:`render_scene` takes it, plus ``"name"`` (its label),
    ``"success"`` and optionally ``"seconds"`` (when it arrived) and ``"distance"`` (metres left)."""
    plt = pyplot()
    n = len(trips)
    if n == 0:
        raise ValueError("render_trips needs at least one trip")
    cols = min(3, n)
    rows = (n + cols - 1) // cols
    # The right-hand strip holds the legend over the height colour bar; a one-row picture is made tall
    # enough for the bar to carry its label.
    strip, height = 2.6, max(4.4 * rows, 6.0)
    fig, axes = plt.subplots(rows, cols, figsize=(4.6 * cols + strip, height), squeeze=False)
    surface = _top_surface(hf)  # one map under every panel
    for k, tr in enumerate(trips):
        ax = axes[k // cols][k % cols]
        image = draw_map(fig, ax, scene, hf, colorbar=False, surface=surface)  # one scale: the shared bar
        name = tr.get("name", f"NPC {k}")
        _draw_trajectory(plt, ax, tr, label=name)
        x0, y0, x1, y1 = fit_view([{**tr, "points": [*tr["points"], *(tr.get("route") or [])]}], pad)
        # Slide the square view inside the map where it fits (no white beyond the map's edge).
        width, depth = hf.nx * hf.cell, hf.ny * hf.cell
        if x1 - x0 <= width:
            x0, x1 = (x0 - min(x0, 0.0) - max(x1 - width, 0.0), x1 - min(x0, 0.0) - max(x1 - width, 0.0))
        if y1 - y0 <= depth:
            y0, y1 = (y0 - min(y0, 0.0) - max(y1 - depth, 0.0), y1 - min(y0, 0.0) - max(y1 - depth, 0.0))
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        if tr.get("success"):
            verdict, colour = f"reached in {tr.get('seconds', 0):.1f} s", "darkgreen"
        else:
            verdict, colour = f"not reached ({tr.get('distance', float('nan')):.1f} m left)", "firebrick"
        ax.set_title(f"{name}: {verdict}", color=colour, fontsize=10)
        ax.tick_params(labelsize=7)
    for k in range(n, rows * cols):
        axes[k // cols][k % cols].axis("off")
    margin = strip / (4.6 * cols + strip)
    fig.legend(handles=_legend_handles(trips, _outlined(surface[1])), loc="upper right", fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout(rect=(0, 0, 1 - margin, 1))
    cax = fig.add_axes((1 - margin + 0.015, 0.06, 0.018, min(0.42, 2.9 / height)))  # 2.9 in: its label
    fig.colorbar(image, cax=cax, label=HEIGHT_LABEL)
    cax.tick_params(labelsize=7)
    cax.yaxis.label.set_size(8)
    out = save_figure(fig, path)
    plt.close(fig)
    return out
