"""``npc-sdk play``, ``export``, ``export-fmu``, ``build-capi`` and ``vectors``: what ships to a host."""

from __future__ import annotations

import argparse
import sys

from npc_sdk.cli import options as opt
from npc_sdk.errors import NpcSdkError
from npc_sdk.task_params import DIFFICULTIES


def add_play(sub, name: str, summary: str | None) -> argparse.ArgumentParser:
    pa = sub.add_parser(
        name,
        **opt.listed(summary),
        description="Play a policy through the npc-sdk runtime with the reference sim as the engine: each "
        "NPC gets a task, the route the sim's navigation query plans on the scene as baked (props placed "
        "since are unknown to it), and the runtime drives it every frame; an NPC that leaves its route gets "
        "a new one. Writes one zoomed panel per NPC (its route, walk, jumps, props, goal, whether it "
        "arrived). Without POLICY.onnx it plays the policy that ships in npc_sdk/policies. Needs the train "
        "extra (the reference sim).",
        formatter_class=opt.DefaultsHelp,
        parents=[
            opt.scene(default="city"),
            opt.props("props on each route, up to (fewer where it has no room)", default=3),
            opt.prop_layout("route"),
            opt.seed("seed of the tasks and sampling", default=0),
        ],
    )
    pa.add_argument(
        "policy",
        nargs="?",
        help="an exported policy, or the name of a shipped one (guided-small.onnx); default: the shipped "
        "route-guided one",
    )
    pa.add_argument("--npcs", type=opt.bounded_int(1, 64), default=6, help="NPCs to send")
    pa.add_argument(
        "--seconds",
        type=opt.bounded_float(0, 3600, lo_open=True),
        default=60.0,
        help="longest play (s), (0, 3600]",
    )
    pa.add_argument("--difficulty", choices=DIFFICULTIES, default="hard", help="their tasks")
    pa.add_argument("-o", "--output", default="play.png", help="PNG to write")
    pa.set_defaults(func=_play)
    return pa


def add_export(sub, name: str, summary: str | None) -> argparse.ArgumentParser:
    ex = sub.add_parser(
        name,
        **opt.listed(summary),
        description="Export a policy to ONNX (spec/onnx.md): inputs visual and linear (and h_in, c_in for "
        "LSTM policies); outputs logits, probs, value, command and action_vector (and h_out, c_out). "
        "The metadata carries the whole contract. The export is checked with onnx.checker and against "
        "torch at batch 1 and 3 (and 20 recurrent steps). The opset is the lowest the graph converts to "
        "(at most 17), with the IR version that goes with it, so older runtimes load it (onnxruntime "
        "1.17, Unity Sentis at 15); --opset N asks for one. With --int8 the OUTPUT is a statically "
        "quantized model (QDQ, calibrated on observations from the policy's scene): it reports its size, "
        "speed and greedy-command agreement against the float model, which it does not keep.",
    )
    ex.add_argument("source", metavar="RUN_OR_CHECKPOINT", help="a run directory or a checkpoint file")
    ex.add_argument("-o", "--output", required=True, help="the .onnx file to write")
    ex.add_argument("--int8", action="store_true", help="write the int8 model (static, QDQ) to OUTPUT")
    ex.add_argument(
        "--opset",
        type=opt.bounded_int(7, 18),
        help="the ONNX opset to write, [7, 18] (default: the lowest the graph needs, at most 17)",
    )
    ex.set_defaults(func=_export)
    return ex


def add_vectors(sub, name: str, summary: str | None) -> argparse.ArgumentParser:
    vc = sub.add_parser(
        name,
        **opt.listed(summary),
        description="Golden vectors (spec/vectors/README.md): recorded host frames in language-neutral "
        "JSON for the controller, the observation, route tracking, sampling and a whole group, from "
        "the Python reference runtime. Without --check, writes them into DIR (the group's from the "
        "shipped policy, or --policy); with --check, replays DIR's vectors on this runtime and lists "
        "every mismatch (exit 1 when there is one).",
    )
    vc.add_argument("-o", "--dir", default="spec/vectors", help="the folder (default spec/vectors)")
    vc.add_argument("--policy", help="the .onnx policy the group's vectors record (default: the shipped one)")
    vc.add_argument("--check", action="store_true", help="replay the vectors in DIR instead of writing")
    vc.set_defaults(func=_vectors)
    return vc


def add_build_capi(sub, name: str, summary: str | None) -> argparse.ArgumentParser:
    bc = sub.add_parser(
        name,
        **opt.listed(summary),
        description="Build libnpc_sdk.so with npc_sdk.h and npc_sdk_env.sh into DIR (spec/c_abi.md). By "
        "default the library is the native core (C99, make and a C compiler; no Python in the host): "
        "it runs the model in onnxruntime's C library, which npc_sdk_env.sh points NPC_ONNXRUNTIME at. "
        "With --python it embeds CPython and runs the Python runtime (cffi embedding mode), which also "
        "runs recurrent (LSTM) policies.",
    )
    bc.add_argument("-o", "--output", required=True, metavar="DIR", help="output directory")
    bc.add_argument(
        "--windows",
        action="store_true",
        help="cross-build the native core for Windows x64 with mingw-w64 instead: npc_sdk.dll, its "
        "import library libnpc_sdk.dll.a, the headers and onnxruntime.dll (from onnxruntime's win_amd64 "
        "wheel, fetched with pip); needs Debian's gcc-mingw-w64-x86-64-posix",
    )
    bc.add_argument(
        "--python",
        action="store_true",
        help="embed CPython and the Python runtime instead of the native core (needs cffi)",
    )
    bc.set_defaults(func=_build_capi)
    return bc


def add_export_fmu(sub, name: str, summary: str | None) -> argparse.ArgumentParser:
    fm = sub.add_parser(
        name,
        **opt.listed(summary),
        description="Build an FMI 2.0 co-simulation FMU of the level-2 character controller and its "
        "animation graph (pythonfmu). Inputs: command, ground_height; outputs: position, yaw, velocity, "
        "animation status and state; every controller parameter is an FMU parameter (spec/fmu.md). The "
        "FMU runs in the host's Python 3 (standard library only); with --native it is the native C core "
        "(a Linux binary, with --win64 a Windows x64 one too, and its C sources; no Python), with the "
        "same variables.",
        parents=[
            opt.controller_params(
                "bake in a controller parameter default (repeatable), e.g. --param walk_speed=1.2"
            )
        ],
    )
    fm.add_argument(
        "--native",
        action="store_true",
        help="build the FMU from the native C core (needs make, a C compiler and fmpy's FMI headers)",
    )
    fm.add_argument(
        "--win64",
        action="store_true",
        help="with --native: also a Windows x64 binary, cross-built with mingw-w64 (Debian's "
        "gcc-mingw-w64-x86-64-posix)",
    )
    fm.add_argument("-o", "--output", required=True, help="the .fmu file to write")
    fm.add_argument("--anim-graph", help="animation graph JSON (default: the shipped humanoid graph)")
    fm.set_defaults(func=_export_fmu)
    return fm


def _play(args: argparse.Namespace) -> int:
    try:
        from npc_sdk.apps.play import play
        from npc_sdk.sim_reference.render import render_trips
        from npc_sdk.sim_reference.scene import load_scene
        from npc_sdk.sim_reference.world import World
    except ImportError as e:
        raise NpcSdkError(
            f"npc-sdk play runs the reference sim, which needs the train extra ({e.name} is missing): "
            "pip install 'npc-sdk[train]'"
        ) from None
    from npc_sdk.policies import resolve_policy

    results = play(
        None if args.policy is None else str(resolve_policy(args.policy)),
        args.scene,
        args.npcs,
        args.seconds,
        args.seed,
        args.difficulty,
        args.props,
        prop_layout=args.prop_layout,
    )
    scene = load_scene(args.scene)
    done = sum(r["success"] for r in results)
    out = render_trips(
        scene,
        World.from_scene(scene).heightfield,
        args.output,
        results,
        title=f"{len(results)} NPCs driven by the npc-sdk runtime on {scene.name}: {done} reached their goal",
    )
    for r in results:
        state = (
            f"reached its goal in {r['seconds']:.1f} s"
            if r["success"]
            else f"{r['distance']:.1f} m from its goal after {args.seconds:g} s"
        )
        props, replans, blocked = len(r["obstacles"]), r["replans"], r["blocked"]
        print(
            f"{r['name']}: {state} ({props} prop{'' if props == 1 else 's'} on its way, "
            f"{replans} new route{'' if replans == 1 else 's'}"
            + (f", {blocked} of them around a place it was blocked at" if blocked else "")
            + ")"
        )
    print(f"{done} of {len(results)} NPCs reached their goal; wrote {out}")
    return 0


def _vectors(args: argparse.Namespace) -> int:
    from npc_sdk.runtime.vectors import make_vectors, replay

    if args.check:
        errors = replay(args.dir)
        for e in errors[:50]:
            print(e, file=sys.stderr)
        print(f"{args.dir}: {'every golden vector replays' if not errors else f'{len(errors)} mismatches'}")
        return 1 if errors else 0
    for path in make_vectors(args.dir, args.policy):
        print(f"wrote {path} ({path.stat().st_size / 1024:.0f} KiB)")
    return 0


def _export(args: argparse.Namespace) -> int:
    from npc_sdk.export.onnx import export_policy

    r = export_policy(args.source, args.output, int8=args.int8, opset=args.opset)
    kind = "the float model it was made from" if r.int8_path else f"wrote {r.path}"
    print(
        f"{kind} ({r.bytes / 2**20:.1f} MiB, opset {r.opset}, IR {r.ir_version}); onnx.checker passed; "
        f"torch parity: max |diff| {r.max_abs_diff:.2g}; {r.parameters:,} parameters, "
        f"{r.flops / 1e6:.2f} MFLOP a decision"
    )
    if r.int8_path:
        # An int8 export fills in every int8 figure.
        assert r.int8_bytes and r.int8_agreement is not None and r.int8_speedup is not None
        print(
            f"wrote {r.int8_path} (int8, {r.int8_bytes / 2**20:.1f} MiB, "
            f"{r.bytes / r.int8_bytes:.1f}x smaller); "
            f"greedy-command agreement {r.int8_agreement:.3f} on held-out scene observations "
            f"({r.int8_decisive_agreement:.3f} where the float model's top two logits differ by >= 0.5; "
            f"mean logit error {r.int8_mean_logit_error:.3f}); "
            f"speed {r.int8_speedup:.2f}x the float model (batch 128, 1 thread)"
        )
        if r.int8_agreement < 0.99:
            print(
                f"warning: the int8 model picks another command than the float model on "
                f"{100 * (1 - r.int8_agreement):.1f} % of held-out observations; measure it with "
                f"`npc-sdk eval {r.int8_path}` before shipping it",
                file=sys.stderr,
            )
    return 0


def _build_capi(args: argparse.Namespace) -> int:
    if args.windows:
        from npc_sdk.native.windows import build_capi_windows

        lib = build_capi_windows(args.output)
        print(
            f"wrote {lib}, {lib.parent / 'libnpc_sdk.dll.a'}, {lib.parent / 'npc_sdk.h'} and onnxruntime.dll"
        )
        return 0
    if args.python:
        from npc_sdk.runtime.capi import build_capi
    else:
        from npc_sdk.native import build_capi

    lib = build_capi(args.output)
    print(f"wrote {lib}, {lib.parent / 'npc_sdk.h'} and {lib.parent / 'npc_sdk_env.sh'}")
    return 0


def _export_fmu(args: argparse.Namespace) -> int:
    if args.win64 and not args.native:
        print("error: --win64 builds the native FMU's Windows binary: add --native", file=sys.stderr)
        return 2
    if args.native:
        from npc_sdk.export.fmu_native import build_native_fmu

        out = build_native_fmu(args.output, args.anim_graph, dict(args.param), win64=args.win64)
    else:
        from npc_sdk.export.fmu import build_fmu

        out = build_fmu(args.output, args.anim_graph, dict(args.param))
    print(f"wrote {out} ({out.stat().st_size / 1024:.0f} KiB)")
    return 0
