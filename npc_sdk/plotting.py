"""Figures. matplotlib is an optional dependency (``pip install npc-sdk[train]``), imported lazily."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from npc_sdk.errors import NpcSdkError

if TYPE_CHECKING:
    from npc_sdk.runtime.timeline import Timeline

__all__ = ["plot_timeline", "pyplot"]


def pyplot() -> Any:
    """matplotlib.pyplot on the non-interactive Agg backend, or an error with the install hint."""
    try:
        import matplotlib
    except ImportError as e:
        raise NpcSdkError(
            "plotting needs matplotlib, which is not installed: pip install 'npc-sdk[train]'"
        ) from e
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: str | Path) -> Path:
    """Write a figure atomically: to a temporary name, then rename."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.stem}.tmp{out.suffix}")
    fig.savefig(tmp, dpi=110)
    tmp.replace(out)
    return out


def plot_timeline(timeline: Timeline, path: str | Path, title: str = "npc-sdk anim simulate") -> Path:
    """Plot height, speeds and the animation state of a simulated command schedule."""
    plt = pyplot()
    rows = timeline.rows
    t = [r.time for r in rows]
    states = list(dict.fromkeys(r.state for r in rows))
    cmap = plt.get_cmap("tab20")
    colour = {s: cmap(i % 20) for i, s in enumerate(states)}

    fig, (ax_z, ax_v, ax_s) = plt.subplots(
        3, 1, figsize=(10, 7), sharex=True, gridspec_kw={"height_ratios": [2, 2, 1]}
    )
    ax_z.plot(t, [r.z for r in rows], color="tab:blue", label="height z (m)")
    ax_z.set_ylabel("height (m)")
    ax_z.set_title(title)
    for name in ("jump_impulse", "land"):
        for i, et in enumerate(timeline.event_times(name)):
            ax_z.axvline(
                et,
                color="tab:red" if name == "jump_impulse" else "tab:green",
                lw=0.8,
                ls="--",
                label=f"event {name}" if i == 0 else None,
            )
    ax_z.legend(loc="upper right", fontsize=8)

    ax_v.plot(t, [r.planar_speed for r in rows], label="planar speed (m/s)")
    ax_v.plot(t, [r.vz for r in rows], label="vertical velocity (m/s)")
    ax_v.plot(t, [r.command for r in rows], ls=":", color="grey", label="command (code)")
    ax_v.set_ylabel("m/s  |  code")
    ax_v.legend(loc="upper right", fontsize=8)

    for seg in timeline.segments():
        ax_s.axvspan(seg.start, seg.end, color=colour[seg.state])
    ax_s.set_yticks([])
    ax_s.set_xlabel("time (s)")
    ax_s.set_ylabel("anim state")
    handles = [plt.Rectangle((0, 0), 1, 1, color=colour[s]) for s in states]
    ax_s.legend(handles, states, loc="upper center", bbox_to_anchor=(0.5, -0.45), ncol=6, fontsize=8)
    fig.tight_layout()
    out = _save(fig, path)
    plt.close(fig)
    return out
