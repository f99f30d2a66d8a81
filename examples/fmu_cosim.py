"""Co-simulate the npc-sdk controller FMU with a terrain, in a master loop written with fmpy.

The terrain is a scene of the reference simulation: each communication step the master asks the
world for the support height under the character (the highest walkable top at or below feet +
step_height) and feeds it to the FMU's ``ground_height`` input, with a command schedule on
``command``. The playground's ramp leads the character up to a 2 m deck; it jumps on the way and
walks off the deck's far edge. Output: a plot of the trajectory over the terrain and of the
animation states over time.

    .venv/bin/python examples/fmu_cosim.py [--fmu controller.fmu] [--scene playground] [-o fmu_cosim.png]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

SCHEDULE = [(0.0, 0), (4.0, 4), (5.2, 0), (15.0, 2), (15.8, 0)]
"""(time s, command): walk, jump on the ramp, walk over the deck and off its edge, turn, walk."""


def cosimulate(
    fmu_path: str, scene: str = "playground", start=(18.0, 3.5, 0.0), stop: float = 17.0, dt: float = 0.02
) -> list[dict]:
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    from npc_sdk.anim_graph import default_graph
    from npc_sdk.runtime.controller import ControllerParams
    from npc_sdk.sim_reference.scene import load_scene
    from npc_sdk.sim_reference.world import World

    world = World.from_scene(load_scene(scene))
    step_height = ControllerParams().step_height
    md = read_model_description(fmu_path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave = FMU2Slave(
        guid=md.guid,
        unzipDirectory=extract(fmu_path),
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="npc",
    )
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.setReal([vr["x0"], vr["y0"], vr["yaw0"]], [start[0], start[1], start[2]])
    slave.exitInitializationMode()
    states = [s.name for s in default_graph().states]
    records = []
    t = 0.0
    x, y, z = start[0], start[1], 0.0
    for k in range(round(stop / dt)):
        t = k * dt
        command = [c for ts, c in SCHEDULE if ts <= t + 1e-9][-1]
        ground = world.support_height(x, y, z, step_height)
        slave.setInteger([vr["command"]], [command])
        slave.setReal([vr["ground_height"]], [ground])
        slave.doStep(currentCommunicationPoint=t, communicationStepSize=dt)
        x, y, z, vz = slave.getReal([vr["x"], vr["y"], vr["z"], vr["vz"]])
        anim, accepted, grounded = slave.getInteger(
            [vr["anim_state"], vr["accepted_command"], vr["grounded"]]
        )
        records.append(
            {
                "t": t + dt,
                "x": x,
                "y": y,
                "z": z,
                "vz": vz,
                "ground": ground,
                "command": command,
                "accepted": accepted,
                "grounded": grounded,
                "anim_state": anim,
                "state": states[anim],
            }
        )
    slave.terminate()
    slave.freeInstance()
    return records


def plot(records: list[dict], out: str | Path, scene: str = "playground") -> Path:
    from npc_sdk.plotting import pyplot, save_figure
    from npc_sdk.sim_reference.render import draw_map
    from npc_sdk.sim_reference.scene import load_scene
    from npc_sdk.sim_reference.world import World

    plt = pyplot()
    fig, (top, side, anim) = plt.subplots(3, 1, figsize=(10, 11), gridspec_kw={"height_ratios": [3, 2, 1]})
    terrain = load_scene(scene)
    draw_map(fig, top, terrain, World.from_scene(terrain).heightfield)  # the terrain under the path
    xs, ys = [r["x"] for r in records], [r["y"] for r in records]
    top.plot(xs, ys, color="tab:red", lw=2, label="trajectory (x, y outputs)")
    top.plot(xs[0], ys[0], "o", color="white", mec="black", label="start")
    top.plot(xs[-1], ys[-1], "s", color="white", mec="black", label="end")
    pad = 4.0
    half = max(max(xs) - min(xs), max(ys) - min(ys)) / 2 + pad
    cx, cy = (max(xs) + min(xs)) / 2, (max(ys) + min(ys)) / 2
    x0 = min(max(cx - half, 0.0), max(terrain.width - 2 * half, 0.0))  # inside the scene
    y0 = min(max(cy - half / 2, 0.0), max(terrain.depth - half, 0.0))
    top.set_xlim(x0, x0 + 2 * half)
    top.set_ylim(y0, y0 + half)
    top.set_title(f"Controller FMU co-simulated with the {scene} terrain (fmpy master loop)")
    top.set_xlabel("x (m)")
    top.set_ylabel("y (m)")
    top.legend(loc="upper left", fontsize=8)
    ts = [r["t"] for r in records]
    side.plot(
        ts,
        [r["ground"] for r in records],
        color="grey",
        lw=3,
        alpha=0.5,
        label="ground_height input (terrain)",
    )
    side.plot(ts, [r["z"] for r in records], color="tab:blue", label="z output (feet)")
    side.set_xlabel("time (s)")
    side.set_ylabel("height (m)")
    side.legend(loc="upper left", fontsize=8)
    names = list(dict.fromkeys(r["state"] for r in records))
    cmap = plt.get_cmap("tab20")
    start = 0.0
    for i, r in enumerate(records):
        if i + 1 == len(records) or records[i + 1]["state"] != r["state"]:
            anim.axvspan(start, r["t"], color=cmap(names.index(r["state"]) % 20))
            start = r["t"]
    anim.set_yticks([])
    anim.set_xlabel("time (s)")
    anim.set_ylabel("anim state")
    handles = [plt.Rectangle((0, 0), 1, 1, color=cmap(i % 20)) for i in range(len(names))]
    anim.legend(handles, names, loc="upper center", bbox_to_anchor=(0.5, -0.5), ncol=5, fontsize=8)
    fig.tight_layout()
    path = save_figure(fig, out)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--fmu", help="controller FMU (default: build one with npc-sdk export-fmu)")
    ap.add_argument("--scene", default="playground")
    ap.add_argument("-o", "--output", default="fmu_cosim.png")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        fmu = args.fmu
        if fmu is None:
            from npc_sdk.export.fmu import build_fmu

            fmu = str(build_fmu(Path(tmp) / "controller.fmu"))
        records = cosimulate(fmu, args.scene)
    path = plot(records, args.output, args.scene)
    peak = max(r["z"] for r in records)
    print(
        f"co-simulated {records[-1]['t']:.1f} s: highest z {peak:.2f} m, final position "
        f"({records[-1]['x']:.2f}, {records[-1]['y']:.2f}, {records[-1]['z']:.2f}); wrote {path}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
