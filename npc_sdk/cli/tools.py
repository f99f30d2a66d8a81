"""``npc-sdk anim ...`` and ``npc-sdk scene ...``: the animation graph's and the scene's tools."""

from __future__ import annotations

import argparse
import sys

from npc_sdk.cli import options as opt


def add_anim_validate(sub, name: str, summary: str | None) -> argparse.ArgumentParser:
    v = sub.add_parser(
        name,
        **opt.listed(summary),
        description="Validate an animation graph JSON document (spec/anim_graph.md). "
        "Prints OK, or the error with the JSON path of the bad field and exits 1.",
    )
    v.add_argument("file", help="path to the animation graph JSON document")
    v.set_defaults(func=_anim_validate)
    return v


def add_anim_simulate(sub, name: str, summary: str | None) -> argparse.ArgumentParser:
    s = sub.add_parser(
        name,
        **opt.listed(summary),
        description="Hold each command of a schedule for --hold seconds on flat ground, stepping the "
        "character controller every --dt seconds, and print the timeline of animation state, "
        "height and velocity (or plot it with --plot).",
        formatter_class=opt.DefaultsHelp,
        parents=[
            opt.controller_params(
                "override a controller parameter (repeatable), e.g. --param jump_height=0.8"
            )
        ],
    )
    s.add_argument(
        "--commands",
        type=opt.command_list,
        required=True,
        help="comma-separated commands: codes 0 forward, 1 backward, 2 turn_left, 3 turn_right, "
        "4 jump, 5 jump_forward, -1 none; or their names",
    )
    s.add_argument(
        "--hold",
        type=opt.bounded_float(0, 600, lo_open=True),
        default=0.5,
        help="seconds each command is held, (0, 600]",
    )
    s.add_argument(
        "--dt",
        type=opt.bounded_float(0, 1, lo_open=True),
        default=0.02,
        help="host frame time in seconds, (0, 1]",
    )
    s.add_argument(
        "--tail",
        type=opt.bounded_float(0, 600),
        default=1.0,
        help="seconds of no command at the end, [0, 600]",
    )
    s.add_argument("--graph", help="animation graph JSON (default: the shipped humanoid graph)")
    s.add_argument("--plot", metavar="PNG", help="write a plot of the timeline to this PNG file")
    s.add_argument("--every", type=opt.bounded_int(1, 10**6), default=1, help="print every Nth frame")
    s.add_argument("--summary", action="store_true", help="print only the state segments and events")
    s.set_defaults(func=_anim_simulate)
    return s


def add_scene_generate(sub, name: str, summary: str | None) -> argparse.ArgumentParser:
    g = sub.add_parser(
        name,
        **opt.listed(summary),
        description="Generate a city of streets, open squares, buildings and towers, ramps, stairs (some "
        "needing jumps), walls, low obstacles and walkways over streets, like the paper's Fig. 8; or, "
        "with --kind, another kind of level (72 x 72 m): rooms (buildings with rooms on two floors, "
        "doors, a corridor, inner stairs with a landing, balconies), compound (a walled compound with "
        "gates, a courtyard, a rampart walk, a tower), terraces (terraces and a quay with drops, gaps to "
        "jump), jumpstairs (platforms reached only by 0.3 m jump stairs). KIND:SEED names the same "
        "level wherever a scene is asked for.",
        formatter_class=opt.DefaultsHelp,
        parents=[opt.seed("random seed (the bundled city uses 7)", default=7)],
    )
    g.add_argument(
        "--kind",
        choices=("city", *opt.LEVEL_KINDS),
        default="city",
        help="what to generate (--size and --height are the city's)",
    )
    g.add_argument(
        "--size",
        type=opt.bounded_float(80, 1000),
        default=400.0,
        help="width and depth in metres, [80, 1000]",
    )
    g.add_argument(
        "--height",
        type=opt.bounded_float(5, 200),
        default=35.0,
        help="scene height in metres (tallest tower), [5, 200]",
    )
    g.add_argument("-o", "--output", required=True, help="scene JSON file to write")
    g.set_defaults(func=_scene_generate)
    return g


def add_scene_validate(sub, name: str, summary: str | None) -> argparse.ArgumentParser:
    sv = sub.add_parser(
        name,
        **opt.listed(summary),
        description="Validate a scene JSON document (spec/scene.md); exits 1 on error.",
    )
    sv.add_argument("file", help="scene JSON, or a bundled scene name: city, playground")
    sv.set_defaults(func=_scene_validate)
    return sv


def _scene_to_file(sub, name: str, summary: str | None, description: str, output: str, func):
    """A ``scene`` command that reads a scene and writes one file (``-o``)."""
    p = sub.add_parser(name, **opt.listed(summary), description=description)
    p.add_argument("scene", help=f"the scene: {opt.SCENE}")
    p.add_argument("-o", "--output", required=True, help=output)
    p.set_defaults(func=func)
    return p


def add_scene_export(sub, name: str, summary: str | None) -> argparse.ArgumentParser:
    return _scene_to_file(
        sub,
        name,
        summary,
        "Write a scene's triangles as a binary glTF 2.0 file (.glb) an engine loads: y up as glTF says "
        "(npc-sdk's x, y, z is glTF's x, z, -y: a rotation, never a mirror), metres, one node and material "
        "per object code and primitive kind, named after the code (ground, wall, building, ramp, stairs, "
        "platform, obstacle), ramps and stairs of another code CODE.KIND (platform.stairs), so that "
        "`scene import` gives the same scene back. Prisms close with their tops, sides and bottoms, ramps "
        "with their slopes, stairs a block per tread, the ground floor a plane; the triangles are the ones "
        "a Recast bake of the scene reads.",
        "the .glb file to write",
        _scene_export,
    )


def add_scene_import(sub, name: str, summary: str | None) -> argparse.ArgumentParser:
    from npc_sdk.sim_reference.mesh_import import UP_AXES, ImportParams

    d = ImportParams()
    im = sub.add_parser(
        name,
        **opt.listed(summary),
        description="Turn a level's triangle mesh (glTF 2.0 .glb/.gltf, or .obj) into a scene the sim, "
        "training, eval and the runtime's hosts use. Node transforms are applied; the file's up axis "
        "(y for glTF by its specification, and for most OBJ exporters) becomes z up by a rotation. "
        "Each node takes an object code from its node, mesh or material name (--codes, then the "
        "default rules in spec/scene.md: *wall*, *floor*, *stair*, *ramp*, *crate*, ...; anything else "
        "is a wall). Pieces named stairs or ramps are fitted as stairs and ramp primitives; the rest "
        "is voxelised as Recast rasterises, into columns of --cell metres: a closed surface is solid "
        "inside, a lone sheet is a floor, a wall a cell thick at least, enclosed pockets of shells "
        "drawn without a bottom filled, and equal columns merged into boxes. The mesh's lowest point "
        "is the ground (z = 0). The scene is checked by the sim's loader and walk graph before it is "
        "written (to a temporary name, then renamed).",
        formatter_class=opt.DefaultsHelp,
    )
    im.add_argument("mesh", help="the level: .glb, .gltf or .obj")
    im.add_argument("-o", "--output", required=True, help="the scene JSON to write")
    im.add_argument("--codes", help="a code mapping file (npc-sdk/codes: globs of names to object codes)")
    im.add_argument("--up", default="y", choices=list(UP_AXES), help="the file's up axis")
    im.add_argument("--scale", type=float, default=1.0, help="metres per file unit (0.01 for centimetres)")
    im.add_argument("--name", help="the scene's name (default: the file's stem)")
    im.add_argument(
        "--cell", type=float, default=d.cell, help="column size (m), the world's heightfield cell"
    )
    im.add_argument(
        "--cell-height", type=float, default=d.cell_height, help="heights are rounded to this (m)"
    )
    im.add_argument("--margin", type=float, default=d.margin, help="open ground around the mesh (m)")
    im.add_argument(
        "--walkable-slope", type=float, default=d.walkable_slope, help="steepest ramp fitted (degrees)"
    )
    im.add_argument(
        "--step-height",
        type=float,
        default=d.step_height,
        help="the body's step (m): air opening by less than this is closed in",
    )
    im.set_defaults(func=_scene_import)
    return im


def add_scene_level(sub, name: str, summary: str | None) -> argparse.ArgumentParser:
    return _scene_to_file(
        sub,
        name,
        summary,
        "Write the level file of a scene (spec/level.md) that the native core memory-maps to cast each "
        "NPC's 30 x 30 image and read its support height itself (npc_level_load): the layered "
        "heightfield of 0.5 m cells, the height ranges of its 4 m blocks, the ramps and stairs whose true "
        "surface the support height reads, and the outlines of flat solids. Images and support heights "
        "are the reference sim's, bit for bit (tests/native/test_level.py).",
        "the level file to write (.npclevel)",
        _scene_level,
    )


def add_scene_render(sub, name: str, summary: str | None) -> argparse.ArgumentParser:
    r = sub.add_parser(
        name,
        **opt.listed(summary),
        description="Write a top-down PNG of a scene: heights as colours, walls, ramps and stairs outlined. "
        "With --episode, overlay an episode in the style of Fig. 11: red walking, blue jumps, the goal "
        "green; the picture is then cropped around the episode unless --full.",
        formatter_class=opt.DefaultsHelp,
        parents=[opt.seed("seed of the played episode", default=0)],
    )
    r.add_argument("scene", help="scene JSON, or a bundled scene name: city, playground")
    r.add_argument(
        "--episode", help="an episode record JSON, or a built-in agent to play one: greedy, random"
    )
    r.add_argument(
        "--difficulty", choices=("easy", "hard"), default="hard", help="task of the played episode"
    )
    r.add_argument("--save-episode", metavar="JSON", help="also write the played episode's record here")
    r.add_argument("--full", action="store_true", help="show the whole scene even with an episode")
    r.add_argument(
        "--floors",
        action="store_true",
        help="three panels instead: the top surface, the ground floor, and the floors above it (for levels "
        "with floors over floors); not with --episode",
    )
    r.add_argument("-o", "--output", required=True, help="PNG file to write")
    r.set_defaults(func=_scene_render)
    return r


def _anim_validate(args: argparse.Namespace) -> int:
    from npc_sdk.anim_graph import load_graph

    g = load_graph(args.file)
    if not g.accepts_commands():
        names = ", ".join(g.states[i].name for i in g.reachable())
        print(
            f"npc-sdk: error: {args.file}: no state the graph reaches ({names}) is interruptible, so it "
            'never accepts a command: make one of them "interruptible": true',
            file=sys.stderr,
        )
        return 1
    print(f"OK: {args.file}: graph {g.name!r}, {len(g.states)} states, {len(g.transitions)} transitions")
    return 0


def _anim_simulate(args: argparse.Namespace) -> int:
    from npc_sdk.anim_graph import load_graph
    from npc_sdk.runtime.controller import ControllerParams
    from npc_sdk.runtime.timeline import format_timeline, simulate_schedule

    graph = load_graph(args.graph) if args.graph else None
    params = ControllerParams.from_dict(dict(args.param), file="--param")

    tl = simulate_schedule(
        args.commands, hold=args.hold, dt=args.dt, params=params, graph=graph, tail=args.tail
    )
    print(format_timeline(tl, every=max(1, args.every), summary=args.summary))
    if args.plot:
        from npc_sdk.plotting import plot_timeline

        print(f"plot written to {plot_timeline(tl, args.plot)}")
    return 0


def _scene_generate(args: argparse.Namespace) -> int:
    from npc_sdk.apps.scenes import write_generated_city, write_generated_level

    if args.kind == "city":
        out, scene = write_generated_city(args.size, args.height, args.seed, args.output)
    else:
        out, scene = write_generated_level(args.kind, args.seed, args.output)
    print(f"wrote {out}: {scene.name}, {len(scene.solids)} solids, {len(scene.spawns)} spawn regions")
    return 0


def _scene_validate(args: argparse.Namespace) -> int:
    from npc_sdk.sim_reference.navgraph import check_scene_runs
    from npc_sdk.sim_reference.scene import load_scene

    s = load_scene(args.file)
    size = f"{s.width:g} x {s.depth:g} x {s.height:g} m"
    spawn_cells, nodes = check_scene_runs(s)
    print(
        f"OK: {args.file}: scene {s.name!r}, {size}, {len(s.solids)} solids, {nodes} walkable cells, "
        f"{spawn_cells} open ground cells in {len(s.spawns)} spawn regions"
    )
    return 0


def _scene_render(args: argparse.Namespace) -> int:
    from npc_sdk.apps.scenes import render_with_episode

    if args.floors:
        if args.episode:
            print("npc-sdk scene render: --floors draws no episode; leave out --episode", file=sys.stderr)
            return 2
        from npc_sdk.apps.scenes import render_floor_panels

        print(f"wrote {render_floor_panels(args.scene, args.output)}")
        return 0
    out, record = render_with_episode(
        args.scene,
        args.output,
        episode=args.episode,
        seed=args.seed,
        difficulty=args.difficulty,
        full=args.full,
        save_episode=args.save_episode,
    )
    if record is not None:
        print(
            f"episode: {record['difficulty']} task, seed {record['seed']}, "
            f"{'success' if record['success'] else 'no success'} after {record['decisions']} decisions, "
            f"walked {record['path_length']:.1f} m (shortest path {record['shortest_path']:.1f} m)"
        )
    print(f"wrote {out}")
    return 0


def _scene_import(args: argparse.Namespace) -> int:
    from npc_sdk.sim_reference.mesh_import import ImportParams, import_level

    params = ImportParams(
        cell=args.cell,
        cell_height=args.cell_height,
        margin=args.margin,
        walkable_slope=args.walkable_slope,
        step_height=args.step_height,
    )
    report = import_level(
        args.mesh, args.output, up=args.up, scale=args.scale, codes=args.codes, params=params, name=args.name
    )
    print("\n".join(report.lines()))
    print(f"wrote {args.output}")
    return 0


def _scene_level(args: argparse.Namespace) -> int:
    from npc_sdk.sim_reference.level_file import write_level
    from npc_sdk.sim_reference.scene import load_scene
    from npc_sdk.sim_reference.world import World

    scene = load_scene(args.scene)
    out = write_level(World.from_scene(scene), args.output)
    print(f"wrote {out}: {scene.name}, {out.stat().st_size / 1024:.0f} KiB")
    return 0


def _scene_export(args: argparse.Namespace) -> int:
    from npc_sdk.apps.scenes import export_scene

    out, scene, triangles = export_scene(args.scene, args.output)
    print(f"wrote {out}: {scene.name}, {triangles} triangles, {out.stat().st_size / 1024:.0f} KiB")
    return 0
