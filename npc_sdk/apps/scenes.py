"""The work behind ``npc-sdk scene``: writing generated scenes and rendering scenes with episodes (the
reference sim's parts put together; the checks of a scene stay in ``sim_reference``)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from npc_sdk.errors import NpcSdkError
from npc_sdk.io import atomic_write_text
from npc_sdk.sim_reference.generator import city_document
from npc_sdk.sim_reference.scene import Scene, load_scene, parse_scene

__all__ = [
    "export_scene",
    "render_floor_panels",
    "render_with_episode",
    "write_generated_city",
    "write_generated_level",
]


def write_generated_city(size: float, height: float, seed: int, path: str | Path) -> tuple[Path, Scene]:
    """Generate a city, validate it, and write it atomically to ``path``."""
    doc = city_document(size, height, seed)
    scene = parse_scene(doc, file=path)
    return atomic_write_text(path, json.dumps(doc, indent=1) + "\n"), scene


def write_generated_level(kind: str, seed: int, path: str | Path) -> tuple[Path, Scene]:
    """Generate a level of ``kind`` (``levels.LEVEL_KINDS``), validate it, and write it atomically."""
    from npc_sdk.sim_reference.levels import level_document

    doc = level_document(kind, seed)
    scene = parse_scene(doc, file=path)
    return atomic_write_text(path, json.dumps(doc, indent=1) + "\n"), scene


def render_floor_panels(scene_ref: str, output: str | Path) -> Path:
    """``render.render_floors`` of ``scene_ref``: its top surface, ground floor and upper floors."""
    from npc_sdk.runtime.controller import ControllerParams
    from npc_sdk.sim_reference.navgraph import WalkGraph
    from npc_sdk.sim_reference.render import render_floors
    from npc_sdk.sim_reference.world import World

    scene = load_scene(scene_ref)
    graph = WalkGraph.from_world(World.from_scene(scene), ControllerParams())
    return render_floors(scene, graph, output)


def render_with_episode(
    scene_ref: str,
    output: str | Path,
    *,
    episode: str | None = None,
    seed: int = 0,
    difficulty: str = "hard",
    full: bool = False,
    save_episode: str | None = None,
) -> tuple[Path, dict[str, Any] | None]:
    """Render ``scene_ref`` to ``output``; with ``episode`` (a record file or a built-in agent) overlay it."""
    from npc_sdk.sim_reference.episodes import POLICIES, load_episode, overlay, record_episode
    from npc_sdk.sim_reference.episodes import save_episode as save
    from npc_sdk.sim_reference.render import fit_view, render_scene
    from npc_sdk.sim_reference.world import World

    scene = load_scene(scene_ref)
    record = None
    if episode is None:
        world = World.from_scene(scene)
    elif episode in POLICIES:
        from npc_sdk.sim_reference.env import NavEnv

        env = NavEnv(scene, difficulty=difficulty)
        world = env.world
        record = record_episode(env, POLICIES[episode](), seed, difficulty)
        if save_episode:
            save(record, save_episode)
    elif Path(episode).exists():
        world = World.from_scene(scene)
        record = load_episode(episode)
    else:
        raise NpcSdkError(
            f"--episode {episode!r}: no such file, and not a built-in agent ({', '.join(POLICIES)})"
        )
    trajectories = [] if record is None else [overlay(record)]
    view = fit_view(trajectories) if trajectories and not full else None
    title = None
    if record is not None:
        title = (
            f"{scene.name}: {record['difficulty']} episode, seed {record['seed']}, "
            f"{'success' if record['success'] else 'failure'} in {record['decisions']} decisions"
        )
    out = render_scene(scene, world.heightfield, output, trajectories=trajectories, title=title, view=view)
    return out, record


def export_scene(scene_ref: str, output: str | Path) -> tuple[Path, Scene, int]:
    """``mesh.scene_glb`` of ``scene_ref`` written atomically to ``output`` (a ``.glb``): the path,
    the scene and how many triangles it holds."""
    from npc_sdk.io import atomic_write
    from npc_sdk.sim_reference.mesh import scene_glb, scene_triangles

    out = Path(output)
    if out.suffix.lower() != ".glb":
        raise NpcSdkError(f"{out}: the output must end in .glb (binary glTF 2.0)")
    scene = load_scene(scene_ref)
    triangles = scene_triangles(scene, kinds=True)
    data = scene_glb(scene, triangles)
    return atomic_write(out, lambda tmp: tmp.write_bytes(data)), scene, len(triangles[1])
