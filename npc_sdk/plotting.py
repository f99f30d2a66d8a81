"""Figures. matplotlib is an optional dependency (``pip install npc-sdk[train]``), imported lazily."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from npc_sdk.errors import NpcSdkError
from npc_sdk.io import atomic_write

if TYPE_CHECKING:
    from npc_sdk.runtime.timeline import Timeline

__all__ = ["moving_average", "plot_success_curves", "plot_timeline", "pyplot", "save_figure"]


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


PICTURE_SUFFIXES = (".png", ".svg", ".pdf", ".jpg", ".jpeg")


def save_figure(fig: Any, path: str | Path) -> Path:
    """Write a figure atomically: to a temporary name, then rename."""
    out = Path(path)
    if not out.is_dir() and out.suffix.lower() not in PICTURE_SUFFIXES:
        raise NpcSdkError(f"{out}: a picture's file name ends in one of {', '.join(PICTURE_SUFFIXES)}")
    return atomic_write(out, lambda tmp: fig.savefig(tmp, dpi=110))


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
    out = save_figure(fig, path)
    plt.close(fig)
    return out


def moving_average(values, window: int = 100) -> list[float]:
    """Moving average over the last ``window`` values at each point (fewer at the start)."""
    out, total, q = [], 0.0, []
    for v in values:
        q.append(float(v))
        total += float(v)
        if len(q) > window:
            total -= q.pop(0)
        out.append(total / len(q))
    return out


def plot_success_curves(
    curves: dict[str, list],
    path: str | Path,
    *,
    window: int = 100,
    title: str = "Success rate, moving average",
    stage_marks: dict[str, dict[str, int]] | None = None,
) -> Path:
    """Moving-average success per episode for one or several runs (Figs. 9 and 10). The axis says
    the window actually used: at most the longest curve's length. The legend sits outside the axes, so
    it never covers a curve's tail."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(10, 5))
    longest = max((len(v) for v in curves.values()), default=0)
    window = max(1, min(window, longest))
    for k, (label, successes) in enumerate(curves.items()):
        ma = moving_average(successes, window)
        (line,) = ax.plot(range(1, len(ma) + 1), ma, label=label, lw=1.5)
        for stage, episode in (stage_marks or {}).get(label, {}).items():
            if stage != "easy" and episode > 0:
                ax.axvline(episode, color=line.get_color(), ls="--", lw=0.8)
                ax.text(episode, 1.01 - 0.05 * k, f" {stage}", color=line.get_color(), fontsize=8, va="top")
    ax.set_xlabel("episode")
    ax.set_ylabel(f"success (moving average of {window})")
    ax.set_ylim(0, 1.05)
    ax.grid(alpha=0.3)
    ax.set_title(title)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, borderaxespad=0.0)
    fig.tight_layout()
    out = save_figure(fig, path)
    plt.close(fig)
    return out
