"""Golden vectors: recorded host frames, in language-neutral JSON (``spec/vectors/``).

Each file holds inputs a host gives and the outputs the Python reference runtime answered, so that
any implementation (the native core, a host's own port of the observation, a JavaScript or C#
rewrite) can replay them and compare:

- ``controller.json``: resets, steps (command, support height, dt) and planar syncs of the character
  controller and its animation player, each with the controller's state after it;
- ``observation.json``: linear frames (the paper's ``L_t`` from a pose, a goal and flags), visual
  frames (integer codes to values) and frame stacks (oldest first, padded with the first frame);
- ``route.json``: a route, the NPC's positions at its decisions, and the route features and route
  fields of each (progress, off_route, blocked, the 16 floats after ``L_t``);
- ``sampling.json``: SplitMix64 words from seeds, and the commands drawn from probabilities;
- ``group.json``: a whole group of route-guided NPCs over 180 frames of 1/60 s with staggered
  decisions: every frame's sensors in, and out each NPC's decision (the model inputs it built, the
  probabilities the model gave, the command), its controller output and its route status. A replay
  feeds the recorded probabilities instead of running the model, so it needs no model file.

Numbers are JSON doubles, written with 17 significant digits (``repr``); images are strings of 900
digits, row-major, row 0 at the top. Tolerance: ``1e-9`` on doubles, ``1e-6`` on float32 values.
numpy and the runtime only. ``npc-sdk vectors -o spec/vectors`` writes them again; ``replay``
checks them against this runtime.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from npc_sdk.anim_graph import parse_graph
from npc_sdk.errors import NpcSdkError
from npc_sdk.io import atomic_write_text
from npc_sdk.runtime.contract import CONTRACT_VERSION, IMAGE_SIZE, linear_size
from npc_sdk.runtime.controller import CharacterController, ControllerOutput, ControllerParams
from npc_sdk.runtime.observation import FrameStack, linear_frame, visual_frames
from npc_sdk.runtime.route import Route, RouteParams, RouteTracker, route_frame
from npc_sdk.runtime.sampling import CommandSampler

__all__ = ["FILES", "TOLERANCE", "image_from_text", "image_text", "make_vectors", "replay"]

FILES = ("controller", "observation", "route", "sampling", "group")
TOLERANCE = {"double": 1e-9, "float32": 1e-6}
# fmt: off
CONTROLLER_FIELDS = (
    "time", "x", "y", "z", "yaw", "vx", "vy", "vz", "yaw_rate", "grounded", "height", "accepted_command",
    "anim_state", "anim_state_name", "clip", "anim_time", "blend_weight", "previous_clip", "events", "ticks",
)
# fmt: on


def image_text(codes: np.ndarray) -> str:
    """A 30 x 30 image of object codes as 900 digits, row-major."""
    return "".join(str(int(c)) for c in np.asarray(codes).reshape(-1))


def image_from_text(text: str) -> np.ndarray:
    if len(text) != IMAGE_SIZE * IMAGE_SIZE or not text.isdigit():
        raise NpcSdkError(f"an image is {len(text)} characters, expected {IMAGE_SIZE * IMAGE_SIZE} digits")
    return np.frombuffer(text.encode(), np.uint8).reshape(IMAGE_SIZE, IMAGE_SIZE) - ord("0")


def _state(o: ControllerOutput) -> dict[str, Any]:
    d = {f: getattr(o, f) for f in CONTROLLER_FIELDS}
    d["grounded"] = bool(d["grounded"])
    d["events"] = list(d["events"])
    return d


def _floats(a: np.ndarray) -> list[float]:
    return [float(x) for x in np.asarray(a, np.float64).reshape(-1)]


def _scene_image(rng: np.random.Generator, frame: int, npc: int) -> np.ndarray:
    """A synthetic view: sky, a horizon of walls and buildings that moves, ground, and a goal blob."""
    img = np.zeros((IMAGE_SIZE, IMAGE_SIZE), np.uint8)
    img[15:] = 1
    for col in range(IMAGE_SIZE):
        top = 15 - int(3 + 3 * math.sin(0.4 * col + 0.3 * frame + npc))
        img[top:15, col] = 2 if (col + frame // 6 + npc) % 4 else 3
    img[16:20, 12 + npc : 15 + npc] = 8
    noise = rng.integers(0, 9, (IMAGE_SIZE, IMAGE_SIZE))
    mask = rng.random((IMAGE_SIZE, IMAGE_SIZE)) < 0.03
    img[mask] = noise[mask]
    return img


# -- recording ---------------------------------------------------------------------------------------


def _controller_contract() -> dict[str, Any]:
    """What a controller is made from: its parameters, the animation graph and the command table
    (the keys of a model's contract that ``npc_controller_create`` reads)."""
    from npc_sdk.anim_graph import default_graph
    from npc_sdk.runtime.contract import COMMANDS

    return {
        "controller_params": ControllerParams().to_dict(),
        "anim_graph": json.loads(default_graph().to_json()),
        "commands": [
            {"code": c.code, "name": c.name, "action_vector": list(c.action_vector)} for c in COMMANDS
        ],
    }


def _controller_cases() -> list[dict[str, Any]]:
    """Scripted frames: walk, turn, jump and land at 60 Hz; other frame rates; stairs; a ledge; a wall."""
    cases = []

    def run(name: str, script: list[tuple]) -> None:
        ctl = CharacterController(ControllerParams())
        ops = []
        for op in script:
            if op[0] == "reset":
                o = ctl.reset(*op[1:])
                ops.append({"reset": list(op[1:]), "out": _state(o)})
            elif op[0] == "step":
                command, support, dt = op[1], op[2](ctl) if callable(op[2]) else op[2], op[3]
                o = ctl.step(command, support, dt)
                ops.append({"step": [command, support, dt], "out": _state(o)})
            else:  # sync
                ctl.sync_planar(*op[1:])
                ops.append({"sync": [op[1], op[2], *(op[3:] or [None, None])]})
        cases.append({"name": name, "ops": ops})

    walk: list[tuple[Any, ...]] = [("reset", 2.0, 3.0, 0.0, 0.5)]
    walk += (
        [("step", 0, 0.0, 1 / 60)] * 40 + [("step", 2, 0.0, 1 / 60)] * 30 + [("step", 3, 0.0, 1 / 60)] * 10
    )
    walk += [("step", 5, 0.0, 1 / 60)] * 6 + [("step", 0, 0.0, 1 / 60)] * 70 + [("step", 4, 0.0, 1 / 60)] * 6
    walk += [("step", -1, 0.0, 1 / 60)] * 70 + [("step", 1, 0.0, 1 / 60)] * 20
    run("walk, turn, jump forward, jump, idle and back up at 60 Hz", walk)
    rates: list[tuple[Any, ...]] = [("reset", 0.0, 0.0, 0.0, 0.0)]
    for dt in (1 / 144, 1 / 30, 0.1, 0.0037, 0.25, 1 / 60):
        rates += [("step", 0, 0.0, dt)] * 8 + [("step", 5, 0.0, dt)] * 3
    run("frames of 1/144, 1/30, 0.1, 0.0037, 0.25 and 1/60 s", rates)

    def stairs(ctl: CharacterController) -> float:  # 0.15 m risers every 0.5 m from x = 1, up to 1.5 m
        return min(max(0.0, math.floor((ctl.x - 1.0) / 0.5) + 1) * 0.15, 1.5) if ctl.x >= 1.0 else 0.0

    run(
        "a flight of 0.15 m risers every 0.5 m",
        [("reset", 0.0, 0.0, 0.0, 0.0)] + [("step", 0, stairs, 1 / 60)] * 240,
    )

    def ledge(ctl: CharacterController) -> float:  # a 2 m drop at x = 2
        return 2.0 if ctl.x < 2.0 else 0.0

    run(
        "walking off a 2 m ledge, falling and landing",
        [("reset", 0.0, 0.0, 2.0, 0.0)] + [("step", 0, ledge, 1 / 60)] * 150,
    )
    wall: list[tuple[Any, ...]] = [("reset", 0.0, 0.0, 0.0, 0.0)]
    for k in range(60):
        wall.append(("step", 0, 0.0, 1 / 60))
        if k >= 20:
            wall.append(("sync", 0.5, 0.0, 0.0, 0.0))  # a wall at x = 0.5 stops the body
    wall += [("step", 5, 0.0, 1 / 60)] * 5
    for _ in range(30):  # in flight the collisions keep stopping it
        wall.append(("step", -1, 0.0, 1 / 60))
        wall.append(("sync", 0.5, 0.0, 0.0, 0.0))
    run("pressed against a wall, then a jump into it", wall)
    return cases


def _observation_cases() -> dict[str, Any]:
    linear = []
    rng = np.random.default_rng(3)
    poses: list[tuple[Any, ...]] = [
        ((0.0, 0.0, 0.0), (3.0, 4.0, 0.0), 0.0, True, False, False, None, 0.0, True),
        ((1.0, 2.0, 0.5), (1.0, 2.0, 0.5), 1.0, True, False, True, 3, 0.9, True),  # on the goal
        ((10.0, -4.0, 12.0), (60.0, 30.0, 0.0), -2.5, False, True, False, 5, -3.0, True),
        ((0.0, 0.0, 40.0), (0.0, 0.0, 0.0), math.pi, True, True, True, 0, 1.5, False),  # VAR1, clipped
    ]
    for _ in range(6):
        p = tuple(float(x) for x in rng.uniform([-50, -50, 0], [50, 50, 20]))
        g = tuple(float(x) for x in rng.uniform([-50, -50, 0], [50, 50, 20]))
        flags = tuple(bool(b) for b in rng.integers(0, 2, 3))
        prev = int(rng.integers(-1, 6))
        poses.append(
            (p, g, float(rng.uniform(-4, 4)), *flags, None if prev < 0 else prev, float(rng.normal()), True)
        )
    for p, g, yaw, grounded, touch_wall, touch_goal, prev, reward, status in poses:
        out = linear_frame(
            p, g, yaw, grounded, p[2], touch_wall, touch_goal, prev, reward, animation_status=status
        )
        linear.append(
            {
                "position": list(p),
                "goal": list(g),
                "yaw": yaw,
                "grounded": grounded,
                "touch_wall": touch_wall,
                "touch_goal": touch_goal,
                "previous_command": -1 if prev is None else prev,
                "reward": reward,
                "animation_status": status,
                "linear": _floats(out),
            }
        )
    img = _scene_image(np.random.default_rng(4), 0, 0)
    visual = [{"image": image_text(img), "visual": _floats(visual_frames(img[None])[0])}]
    stack = FrameStack(4, True)
    frames, stacks = [], []
    for k in range(6):
        im = _scene_image(np.random.default_rng(10 + k), k, 1)
        lin = linear_frame(
            (k, 0.5 * k, 0.0),
            (20.0, 5.0, 0.0),
            0.1 * k,
            True,
            0.0,
            k == 2,
            False,
            None if k == 0 else k % 6,
            0.01 * k,
        )
        v = visual_frames(im[None])[0]
        if k == 0:
            stack.reset(v, lin)
        else:
            stack.push(v, lin)
        frames.append({"image": image_text(im), "linear_frame": _floats(lin)})
        stacks.append(
            {"linear": _floats(stack.linear), "visual_first_values": _floats(stack.visual[:, 0, :4])}
        )
    return {
        "linear_frames": linear,
        "visual_frames": visual,
        "stack": {
            "frames": 4,
            "pushed": frames,
            "after_each": stacks,
            "note": "frame 0 resets the stack (every slot holds it); each later frame is pushed; "
            "visual_first_values: the first 4 values of row 0 of each slot, oldest first",
        },
    }


def _route_case(params: RouteParams) -> dict[str, Any]:
    waypoints = [
        (0.0, 0.0, 0.0),
        (10.0, 0.0, 0.0),
        (10.0, 5.0, 0.0),
        (11.0, 5.0, 0.9),
        (11.5, 5.0, 0.9),
        (14.0, 5.0, 0.9),
        (16.0, 5.0, 0.0),
        (30.0, 5.0, 0.0),
        (30.0, 60.0, 0.0),
    ]
    kinds = [0, 0, 0, 2, 1, 0, 3, 0, 0]
    route = Route(waypoints, kinds)
    tracker = RouteTracker(route, params)
    walk = [(0.5 * k, 0.3 * math.sin(k / 3), 0.0) for k in range(20)]
    walk += [(10.0, 0.25 * k, 0.0) for k in range(21)]
    walk += [(10.4, 5.0, 0.0)] * 45  # held before the jump: blocked after 4 s
    walk += [(11.2, 5.0, 0.9), (13.0, 5.0, 0.9), (15.0, 5.0, 0.9), (16.5, 5.0, 0.0), (20.0, 9.0, 0.0)]  # off
    walk += [(30.0, 5.0 + 2.0 * k, 0.0) for k in range(28)]
    steps = []
    for k, p in enumerate(walk):
        yaw = 0.2 * k
        f = tracker.update(p, 0.1)
        frame = route_frame(f, p, yaw, params)
        steps.append(
            {
                "position": list(p),
                "elapsed": 0.1,
                "yaw": yaw,
                **_features_json(f),
                "route_fields": _floats(frame),
            }
        )
    return {
        "params": params.to_dict(),
        "waypoints": [list(w) for w in waypoints],
        "kinds": kinds,
        "updates": steps,
    }


def _features_json(f) -> dict[str, Any]:
    """What ``route.json`` records of one update's route features."""
    opt = {k: None if getattr(f, k) is None else list(getattr(f, k)) for k in ("goal", "blocked_at")}
    return {"segment": f.segment, "progress": f.progress, "target": list(f.target), "next_kind": f.next_kind,
            "next_distance": f.next_distance, "next_end": list(f.next_end), "remaining": f.remaining,
            "off_route": bool(f.off_route), "goal": opt["goal"], "blocked": bool(f.blocked),
            "blocked_at": opt["blocked_at"]}  # fmt: skip


def _sampling_case() -> dict[str, Any]:
    words = {}
    for seed in (0, 1, 42, 2**64 - 1):
        s = CommandSampler(seed)
        words[str(seed)] = [f"0x{s.next_u64():016X}" for _ in range(5)]
    rng = np.random.default_rng(5)
    s = CommandSampler(7)
    draws = []
    for k in range(40):
        p = rng.dirichlet(np.ones(6)).astype(np.float32)
        if k % 10 == 3:
            p[[1, 4]] = 0.0
        draws.append({"probs": _floats(p), "command": s.sample(p.tolist())})
    return {
        "words": words,
        "seed": 7,
        "draws": draws,
        "note": "probs are float32 values widened to doubles; one word per draw",
    }


def _metadata(sidecar: dict[str, Any]) -> dict[str, str]:
    """The metadata strings of a model from its ``X.npc.json`` (the sidecar holds them parsed)."""
    out = {}
    for k, v in sidecar.items():
        if isinstance(v, str):
            out[k] = v
        elif isinstance(v, bool):
            out[k] = "true" if v else "false"
        elif isinstance(v, (int, float)):
            out[k] = repr(v)
        else:
            out[k] = json.dumps(v)
    return out


class _RecordedPolicy:
    """A policy that answers with recorded probabilities and keeps the inputs it was given: what a
    group replay needs of the model. ``record`` (an OnnxPolicy) runs the real model instead."""

    def __init__(self, sidecar: dict[str, Any], path: str, probs=None, record=None) -> None:
        from npc_sdk.runtime.policy import contract_from_metadata

        self.contract = contract_from_metadata(_metadata(sidecar), path)
        if self.contract.recurrent:
            raise NpcSdkError(f"{path}: golden vectors of the group take a feed-forward policy")
        self.path, self.recurrent = Path(path), False
        self._probs, self._record = probs, record
        self.calls: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []

    def initial_state(self, batch: int):
        return None

    def run(self, visual, linear, state=None, check_values=True):
        if self._record is not None:
            probs = self._record.run(visual, linear)["probs"]
        else:
            probs = self._probs[len(self.calls)]
        probs = np.asarray(probs, np.float32)
        self.calls.append((np.array(visual), np.array(linear), probs))
        return {"probs": probs, "command": probs.argmax(axis=1)}


def _group_npcs():
    """Three NPCs with their routes: into a wall, up a step, up a riser that needs a jump."""
    return [
        ((2.0, 2.0, 0.0), 0.0, (20.0, 2.0, 0.0), [(2.0, 2.0, 0.0), (20.0, 2.0, 0.0)], [0, 0]),
        (
            (2.0, 6.0, 0.0),
            0.3,
            (12.0, 12.0, 0.3),
            [(2.0, 6.0, 0.0), (4.0, 6.0, 0.0), (4.5, 6.0, 0.3), (12.0, 12.0, 0.3)],
            [0, 0, 1, 0],
        ),
        (
            (3.0, 10.0, 0.0),
            -1.2,
            (30.0, 10.0, 0.5),
            [(3.0, 10.0, 0.0), (4.7, 10.0, 0.0), (5.7, 10.0, 0.5), (30.0, 10.0, 0.5)],
            [0, 0, 2, 0],
        ),
    ]


def _play_group(group, npcs, frames: int, script=None) -> list[dict[str, Any]]:
    """The host's frames: its "physics" moves each body by the last velocity; a wall at x = 5 stops
    the first NPC, a 0.3 m step at x = 4.25 lifts the second, a 0.5 m riser at x = 5.2 stops the
    third until it jumps onto it. ``script``
    (recorded frames) replaces the sensors when replaying."""
    rng = np.random.default_rng(11)
    pose = {k: list(n[0]) for k, n in enumerate(npcs)}
    vel = {k: (0.0, 0.0) for k in range(len(npcs))}
    out_frames = []
    for f in range(frames):
        if script is not None:
            sensors = {int(k): _sensors_from(s) for k, s in script[f]["sensors"].items()}
        else:
            due = set(group.deciding())
            sensors = {}
            for k in range(len(npcs)):
                x, y, z = pose[k]
                x, y = x + vel[k][0] / 60, y + vel[k][1] / 60
                touched, v = False, None
                if k == 0 and x > 5.0:  # a wall across the corridor
                    x, touched, v = 5.0, True, (0.0, vel[k][1])
                if k == 2 and x > 5.2 and z < 0.2:  # a 0.5 m riser: a wall until the NPC jumps it
                    x, touched, v = 5.2, True, (0.0, vel[k][1])
                support = 0.0
                if k == 1 and x > 4.25:
                    support = 0.3  # a 0.3 m step, walked up
                if k == 2 and x > 5.2 and z + 0.3 >= 0.5:
                    support = 0.5
                s = {"position": (x, y, z), "support_height": support, "touch_wall": touched}
                if v is not None:
                    s["velocity"] = v
                if k in due:
                    s["visual"] = _scene_image(rng, f, k)
                sensors[k] = s
        out = group.update(1 / 60, sensors)
        outputs: dict[str, Any] = {}
        record = {
            "dt": 1 / 60,
            "sensors": {str(k): _sensors_json(s) for k, s in sensors.items()},
            "outputs": outputs,
        }
        for k, o in out.items():
            c = o.controller
            pose[k], vel[k] = [c.x, c.y, c.z], (c.vx, c.vy)
            outputs[str(k)] = _output_json(o)
        out_frames.append(record)
    return out_frames


def _output_json(o) -> dict[str, Any]:
    """What ``group.json`` records of one NPC's output."""
    c = o.controller
    pose = {k: getattr(c, k) for k in ("x", "y", "z", "yaw", "vx", "vy", "vz")}
    return {"command": o.command, "decided": o.decided, **pose, "grounded": bool(c.grounded),
            "anim_state": c.anim_state, "anim_time": c.anim_time, "reached_goal": o.reached_goal,
            "off_route": o.off_route, "route_progress": o.route_progress, "blocked": o.blocked}  # fmt: skip


def _sensors_json(s: dict[str, Any]) -> dict[str, Any]:
    d = {
        "position": list(s["position"]),
        "support_height": s["support_height"],
        "touch_wall": s["touch_wall"],
    }
    if "velocity" in s:
        d["velocity"] = list(s["velocity"])
    if "visual" in s:
        d["visual"] = image_text(s["visual"])
    return d


def _sensors_from(d: dict[str, Any]) -> dict[str, Any]:
    s = {
        "position": tuple(d["position"]),
        "support_height": d["support_height"],
        "touch_wall": d["touch_wall"],
    }
    if d.get("velocity") is not None:
        s["velocity"] = tuple(d["velocity"])
    if "visual" in d:
        s["visual"] = image_from_text(d["visual"])
    return s


def _group_case(policy_path: Path) -> dict[str, Any]:
    from npc_sdk.runtime.group import NpcGroup
    from npc_sdk.runtime.policy import OnnxPolicy

    sidecar_path = policy_path.with_name(policy_path.stem + ".npc.json")
    sidecar = json.loads(sidecar_path.read_text(encoding="utf-8"))
    policy = _RecordedPolicy(sidecar, str(policy_path), record=OnnxPolicy(policy_path))
    group = NpcGroup(policy, greedy=False, seed=3)  # type: ignore[arg-type]
    npcs = _group_npcs()
    for p, yaw, goal, w, kinds in npcs:
        group.add(p, yaw, goal, route=Route(w, kinds))
    frames = _play_group(group, npcs, 180)
    decisions = [
        {
            "linear": [_floats(row) for row in lin],
            "visual_mean": [float(v.mean()) for v in vis],
            "probs": [_floats(row) for row in probs],
        }
        for vis, lin, probs in policy.calls
    ]
    return {
        "contract": json.dumps(sidecar),
        "greedy": False,
        "seed": 3,
        "npcs": [
            {
                "position": list(p),
                "yaw": yaw,
                "goal": list(g),
                "route": {"waypoints": [list(x) for x in w], "kinds": k},
            }
            for p, yaw, g, w, k in npcs
        ],
        "frames": frames,
        "decisions": decisions,
        "note": "decisions[k] is the k-th model call, its rows the NPCs deciding on that frame in row order "
        "(the ones whose output says decided): linear is the model's linear input row (T x F floats, "
        "oldest first), visual_mean the mean of its visual input row, probs what the model answered",
    }


def make_vectors(out_dir: str | Path, policy_path: str | Path | None = None) -> list[Path]:
    """Write the golden vectors into ``out_dir`` (the group's from ``policy_path``, default the
    shipped route-guided policy)."""
    from npc_sdk.policies import policy_path as shipped

    out = Path(out_dir)
    params = RouteParams()
    model = Path(policy_path) if policy_path is not None else shipped()
    docs = {
        "controller": {
            "contract": json.dumps(_controller_contract()),
            "cases": _controller_cases(),
        },
        "observation": _observation_cases(),
        "route": _route_case(params),
        "sampling": _sampling_case(),
        "group": _group_case(model),
    }
    written = []
    for name, doc in docs.items():
        body = {"contract_version": CONTRACT_VERSION, "tolerance": TOLERANCE, **doc}
        path = out / f"{name}.json"
        atomic_write_text(path, json.dumps(body, indent=1, allow_nan=False) + "\n")
        written.append(path)
    return written


# -- replay ------------------------------------------------------------------------------------------


def _close(a, b, tol: float) -> bool:
    if isinstance(a, (list, tuple)):
        return (
            isinstance(b, (list, tuple))
            and len(a) == len(b)
            and all(_close(x, y, tol) for x, y in zip(a, b, strict=True))
        )
    if isinstance(a, float) or isinstance(b, float):
        return a is not None and b is not None and math.isclose(a, b, rel_tol=0, abs_tol=tol)
    return a == b


def _compare(where: str, want: dict[str, Any], got: dict[str, Any], tol: float, errors: list[str]) -> None:
    for k, v in want.items():
        if not _close(v, got.get(k), tol):
            errors.append(f"{where}: {k} is {got.get(k)!r}, expected {v!r}")


def replay(folder: str | Path) -> list[str]:
    """Replay every golden vector in ``folder`` on this runtime; the mismatches (empty: all equal)."""
    folder = Path(folder)
    errors: list[str] = []
    docs = {}
    for name in FILES:
        path = folder / f"{name}.json"
        try:
            docs[name] = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as e:
            raise NpcSdkError(f"{path}: golden vectors cannot be read ({e})") from e
    tol, tol32 = TOLERANCE["double"], TOLERANCE["float32"]
    for case in docs["controller"]["cases"]:
        contract = json.loads(docs["controller"]["contract"])
        graph = parse_graph(contract["anim_graph"])
        ctl = CharacterController(ControllerParams.from_dict(contract["controller_params"]), graph)
        for i, op in enumerate(case["ops"]):
            where = f"controller.json {case['name']!r} op {i}"
            if "reset" in op:
                _compare(where, op["out"], _state(ctl.reset(*op["reset"])), tol, errors)
            elif "step" in op:
                _compare(where, op["out"], _state(ctl.step(*op["step"])), tol, errors)
            else:
                x, y, vx, vy = op["sync"]
                ctl.sync_planar(x, y, vx, vy)
    obs = docs["observation"]
    for i, c in enumerate(obs["linear_frames"]):
        got = linear_frame(
            c["position"],
            c["goal"],
            c["yaw"],
            c["grounded"],
            c["position"][2],
            c["touch_wall"],
            c["touch_goal"],
            None if c["previous_command"] < 0 else c["previous_command"],
            c["reward"],
            animation_status=c["animation_status"],
        )
        if len(got) != linear_size(c["animation_status"]) or not _close(c["linear"], _floats(got), tol32):
            errors.append(f"observation.json linear_frames[{i}]: {_floats(got)} != {c['linear']}")
    for i, c in enumerate(obs["visual_frames"]):
        got = visual_frames(image_from_text(c["image"])[None])[0]
        if not _close(c["visual"], _floats(got), tol32):
            errors.append(f"observation.json visual_frames[{i}] differs")
    stack = FrameStack(obs["stack"]["frames"], True)
    for i, (f, want) in enumerate(zip(obs["stack"]["pushed"], obs["stack"]["after_each"], strict=True)):
        v, lin = visual_frames(image_from_text(f["image"])[None])[0], np.array(f["linear_frame"], np.float32)
        stack.reset(v, lin) if i == 0 else stack.push(v, lin)
        if not _close(want["linear"], _floats(stack.linear), tol32) or not _close(
            want["visual_first_values"], _floats(stack.visual[:, 0, :4]), tol32
        ):
            errors.append(f"observation.json stack frame {i} differs")
    r = docs["route"]
    params = RouteParams.from_dict(r["params"])
    tracker = RouteTracker(Route(r["waypoints"], r["kinds"]), params)
    for i, u in enumerate(r["updates"]):
        f = tracker.update(u["position"], u["elapsed"])
        features = _features_json(f)
        _compare(f"route.json update {i}", {k: u[k] for k in features}, features, tol, errors)
        frame = _floats(route_frame(f, u["position"], u["yaw"], params))
        if not _close(u["route_fields"], frame, tol32):
            errors.append(f"route.json update {i}: route fields {frame} != {u['route_fields']}")
    s = docs["sampling"]
    for seed, words in s["words"].items():
        sampler = CommandSampler(int(seed))
        drawn = [f"0x{sampler.next_u64():016X}" for _ in words]
        if drawn != words:
            errors.append(f"sampling.json seed {seed}: words {drawn} != {words}")
    sampler = CommandSampler(s["seed"])
    for i, d in enumerate(s["draws"]):
        if sampler.sample(d["probs"]) != d["command"]:
            errors.append(f"sampling.json draw {i}: another command than {d['command']}")
    errors += _replay_group(docs["group"])
    return errors


def _replay_group(doc: dict[str, Any]) -> list[str]:
    from npc_sdk.runtime.group import NpcGroup

    errors: list[str] = []
    probs = [np.array(d["probs"], np.float32) for d in doc["decisions"]]
    policy = _RecordedPolicy(json.loads(doc["contract"]), "group.json", probs=probs)
    group = NpcGroup(policy, greedy=doc["greedy"], seed=doc["seed"])  # type: ignore[arg-type]
    npcs = []
    for n in doc["npcs"]:
        group.add(
            n["position"], n["yaw"], n["goal"], route=Route(n["route"]["waypoints"], n["route"]["kinds"])
        )
        npcs.append(n)
    tol, tol32 = doc["tolerance"]["double"], doc["tolerance"]["float32"]
    for f, frame in enumerate(doc["frames"]):
        sensors = {int(k): _sensors_from(s) for k, s in frame["sensors"].items()}
        calls = len(policy.calls)
        out = group.update(frame["dt"], sensors)
        if len(policy.calls) > calls:
            want = doc["decisions"][calls]["linear"]
            if not _close(want, [_floats(row) for row in policy.calls[-1][1]], tol32):
                errors.append(f"group.json frame {f}: the model's linear input differs")
        for k, o in out.items():
            _compare(f"group.json frame {f} NPC {k}", frame["outputs"][str(k)], _output_json(o), tol, errors)
    if len(policy.calls) != len(doc["decisions"]):
        errors.append(f"group.json: {len(policy.calls)} model calls, expected {len(doc['decisions'])}")
    return errors
