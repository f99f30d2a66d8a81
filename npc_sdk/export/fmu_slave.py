"""The FMI 2.0 co-simulation slave of the npc-sdk character controller (built by ``npc-sdk export-fmu``).

This module is copied into the FMU as its model script, next to a copy of the ``npc_sdk`` modules the
controller needs (``runtime.controller``, ``runtime.contract``, ``anim_graph``: standard library
only). It drives ``npc_sdk.runtime.controller.CharacterController`` itself: no second implementation.
One FMU step of ``h`` seconds is one ``CharacterController.step(command, ground_height, h)``.
"""

from __future__ import annotations

import json
import math
from dataclasses import fields
from pathlib import Path
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import DefaultExperiment, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Initial, Fmi2Status

from npc_sdk.anim_graph import parse_graph
from npc_sdk.errors import InputError, NpcSdkError
from npc_sdk.runtime.contract import CONTRACT_VERSION, NO_COMMAND, NUM_COMMANDS
from npc_sdk.runtime.controller import CharacterController, ControllerParams

MAX_COORDINATE = 1e6
"""Positions and heights beyond this many metres are refused, as the runtime refuses them."""

GRAPH_RESOURCE = "anim_graph.json"
PARAMS_RESOURCE = "params.json"
UNITS = {
    "m": {"m": 1},
    "s": {"s": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s^2": {"m": 1, "s": -2},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
}


class UnitReal(Real):
    """A Real variable with an FMI unit (pythonfmu's Real has none)."""

    def __init__(self, name: str, unit: str | None = None, **kwargs) -> None:
        super().__init__(name, **kwargs)
        self.unit = unit

    def to_xml(self) -> Element:
        node = super().to_xml()
        if self.unit:
            node.find("Real").set("unit", self.unit)
        return node


class NpcController(Fmi2Slave):
    """The level-2 character controller and its animation graph as a co-simulation unit."""

    author = "npc-sdk"
    description = "npc-sdk character controller (level 2 of the two-level control) with its animation graph"
    version = CONTRACT_VERSION
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=10.0, step_size=1.0 / 60.0)
    """10 s at the controller's own tick (the model description's DefaultExperiment)."""

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        defaults = ControllerParams()
        start = dict(defaults.to_dict())
        resources = Path(self.resources) if self.resources else None
        if resources is not None and (resources / PARAMS_RESOURCE).exists():
            start.update(json.loads((resources / PARAMS_RESOURCE).read_text()))
        self._register_parameters(start)
        self._register_inputs()
        self._register_outputs()
        self._ctl: CharacterController | None = None
        self._bad: str | None = None
        """Why the parameters were refused at initialisation (None when they were not)."""
        self._time: float | None = None
        """Where the next step must start: the end of the last one (None before the first)."""
        self._initialized = False
        """Past fmi2ExitInitializationMode: the fixed parameters may no longer change."""
        self._call_error: str | None = None
        """A bad fmi2Set* call (an unknown value reference, a variable of another type, an output, a
        fixed parameter after initialisation): every later step is refused with it until fmi2Reset."""

    def _register_parameters(self, start: dict) -> None:
        """Every controller parameter (from ``start``) and the initial pose, as fixed parameters."""
        for f in fields(ControllerParams):
            setattr(self, f.name, float(start[f.name]))
            self.register_variable(
                UnitReal(
                    f.name,
                    unit=f.metadata["unit"],
                    causality=Fmi2Causality.parameter,
                    variability=Fmi2Variability.fixed,
                    description=f.metadata["doc"][:200],
                )
            )
        self.x0 = self.y0 = self.z0 = self.yaw0 = 0.0
        for name, unit, doc in (
            ("x0", "m", "initial x"),
            ("y0", "m", "initial y"),
            ("z0", "m", "initial height"),
            ("yaw0", "rad", "initial yaw around +z from +x"),
        ):
            self.register_variable(
                UnitReal(
                    name,
                    unit=unit,
                    causality=Fmi2Causality.parameter,
                    variability=Fmi2Variability.fixed,
                    description=doc,
                )
            )

    def _register_inputs(self) -> None:
        """The command and the support height under the feet."""
        self.command = NO_COMMAND
        self.ground_height = 0.0
        self.register_variable(
            Integer(
                "command",
                causality=Fmi2Causality.input,
                variability=Fmi2Variability.discrete,
                description="command 0..5 (spec/commands.md), -1 for none",
            )
        )
        self.register_variable(
            UnitReal(
                "ground_height",
                unit="m",
                causality=Fmi2Causality.input,
                variability=Fmi2Variability.continuous,
                description="support height under the feet (highest walkable top "
                "at or below feet + step_height)",
            )
        )

    def _register_outputs(self) -> None:
        """The pose, velocity and animation status the controller computes."""
        self.x = self.y = self.z = self.yaw = self.vx = self.vy = self.vz = 0.0
        self.height = self.anim_time = 0.0
        self.grounded = 1
        self.anim_state = 0
        self.accepted_command = NO_COMMAND
        outputs: tuple[tuple[str, str | None, str], ...] = (
            ("x", "m", "position x"),
            ("y", "m", "position y"),
            ("z", "m", "height of the feet"),
            ("yaw", "rad", "heading around +z from +x"),
            ("vx", "m/s", "velocity x"),
            ("vy", "m/s", "velocity y"),
            ("vz", "m/s", "vertical velocity"),
            ("height", "m", "h_t of the animation status: feet above the ground floor"),
            ("anim_time", None, "normalised time in the current clip, [0, 1]"),
        )
        for name, out_unit, doc in outputs:
            self.register_variable(
                UnitReal(
                    name,
                    unit=out_unit,
                    causality=Fmi2Causality.output,
                    variability=Fmi2Variability.continuous,
                    initial=Fmi2Initial.calculated,
                    description=doc,
                )
            )
        for name, doc in (
            ("grounded", "g_t of the animation status: 1 on a floor, 0 in flight"),
            ("anim_state", "animation state id (its index in the graph's states)"),
            ("accepted_command", "the command the controller is executing"),
        ):
            self.register_variable(
                Integer(
                    name,
                    causality=Fmi2Causality.output,
                    variability=Fmi2Variability.discrete,
                    initial=Fmi2Initial.calculated,
                    description=doc,
                )
            )

    def to_xml(self, model_options=None):
        root = super().to_xml(model_options or {})
        units = Element("UnitDefinitions")
        for name, base in UNITS.items():
            u = SubElement(units, "Unit", {"name": name})
            SubElement(u, "BaseUnit", {k: str(v) for k, v in base.items()})
        # Outputs computed at initialisation are InitialUnknowns (FMI 2.0 section 2.2.8).
        structure = root.find("ModelStructure")
        initial = Element("InitialUnknowns")
        for i, v in enumerate(self.vars.values()):
            if v.causality == Fmi2Causality.output:
                SubElement(initial, "Unknown", {"index": str(i + 1)})
        structure.append(initial)
        tags = [child.tag for child in root]
        after = tags.index("CoSimulation") + 1 if "CoSimulation" in tags else 0  # FMI 2.0 element order
        root.insert(after, units)
        return root

    def _graph(self):
        if not self.resources:
            return None
        path = Path(self.resources) / GRAPH_RESOURCE
        return parse_graph(json.loads(path.read_text()), file=GRAPH_RESOURCE) if path.exists() else None

    # pythonfmu turns any exception from a setter into fmi2Fatal, which ends every instance of the FMU;
    # a bad call is the master's error (fmi2Error in the standard, as the native FMU returns). So the
    # setters check every reference before they take a value, log the error (status fmi2Error in the
    # logger) and take nothing of the call; the instance then refuses every step (fmi2Discard) with
    # that reason, as the standard asks of an instance after fmi2Error, until fmi2Reset.

    def set_real(self, vrs, values) -> None:
        if self._settable(vrs, Real, "fmi2SetReal", "a Real"):
            super().set_real(vrs, values)

    def set_integer(self, vrs, values) -> None:
        if self._settable(vrs, Integer, "fmi2SetInteger", "an Integer"):
            super().set_integer(vrs, values)

    def set_boolean(self, vrs, values) -> None:
        self._settable(vrs, None, "fmi2SetBoolean", "a Boolean")

    def set_string(self, vrs, values) -> None:
        self._settable(vrs, None, "fmi2SetString", "a String")

    def _settable(self, vrs, kind, call: str, type_name: str) -> bool:
        """Whether every reference of ``vrs`` names a variable of ``kind`` that may be set now; if not,
        the error is logged and kept (the call takes nothing)."""
        for vr in vrs:
            var = self.vars.get(vr)
            if var is None or kind is None or not isinstance(var, kind):
                what = "no variable" if var is None else f"{var.name}, not {type_name} variable"
                why = f"value reference {vr} is {what}"
            elif var.causality == Fmi2Causality.output:
                why = f"{var.name} (value reference {vr}) is an output: it may not be set"
            elif self._initialized and var.causality == Fmi2Causality.parameter:
                why = f"{var.name} (value reference {vr}) is a fixed parameter: set it before initialization"
            else:
                continue
            self._call_error = f"{call}: {why}; the instance refuses every step until fmi2Reset"
            self.log(self._call_error, Fmi2Status.error)
            return False
        return True

    def exit_initialization_mode(self) -> None:
        self._initialized = True
        try:
            for name in ("x0", "y0", "z0", "yaw0"):
                value = float(getattr(self, name))
                if not (math.isfinite(value) and abs(value) <= MAX_COORDINATE):
                    raise InputError(f"parameter {name} is {value}, expected a finite number within 1e6")
            params = ControllerParams(
                **{f.name: float(getattr(self, f.name)) for f in fields(ControllerParams)}
            )
            self._ctl = CharacterController(
                params, self._graph(), x=self.x0, y=self.y0, z=self.z0, yaw=self.yaw0
            )
        except NpcSdkError as e:
            # pythonfmu turns any exception here into fmi2Fatal, which kills the instance: log the
            # error instead and refuse every step with it (fmi2Discard), so the master can read why,
            # correct the parameters and call fmi2Reset.
            self._bad = f"bad parameters: {e}"
            self.log(self._bad, Fmi2Status.error)
            self._ctl = None
            return
        self._bad = None
        self._publish(self._ctl.reset(self.x0, self.y0, self.z0, self.yaw0))

    def _publish(self, o) -> None:
        self.x, self.y, self.z, self.yaw = o.x, o.y, o.z, o.yaw
        self.vx, self.vy, self.vz = o.vx, o.vy, o.vz
        self.height, self.anim_time = o.height, o.anim_time
        self.grounded = 1 if o.grounded else 0
        self.anim_state = o.anim_state
        self.accepted_command = o.accepted_command

    def do_step(self, current_time: float, step_size: float) -> bool:
        """One step; a bad input logs an error and refuses the step (fmi2Discard), changing nothing.

        pythonfmu reports a False return as fmi2Discard and a raised exception as fmi2Fatal, which would
        leave the instance unusable; refusing the step lets the host correct the input and retry.
        """
        if self._call_error is not None:
            self.log(self._call_error, Fmi2Status.error)
            return False
        if self._ctl is None:
            self.log(self._bad or "do_step before initialization", Fmi2Status.error)
            return False
        t, h = float(current_time), float(step_size)
        if not (math.isfinite(t) and math.isfinite(h) and h > 0):
            self.log(f"step at t = {t} of {h} s: expected a finite time and a step > 0", Fmi2Status.error)
            return False
        if self._time is not None and abs(t - self._time) > 1e-9 * max(1.0, abs(t)):
            self.log(
                f"step at t = {t!r} s, but the last step ended at {self._time!r} s: the time may not run "
                "backwards or jump",
                Fmi2Status.error,
            )
            return False
        command, ground = int(self.command), float(self.ground_height)
        if not NO_COMMAND <= command < NUM_COMMANDS:
            self.log(f"input command is {command}: expected -1..{NUM_COMMANDS - 1}", Fmi2Status.error)
            return False
        if not (math.isfinite(ground) and abs(ground) <= MAX_COORDINATE):
            self.log(
                f"input ground_height is {ground}: expected a finite height within 1e6 m", Fmi2Status.error
            )
            return False
        try:
            self._publish(self._ctl.step(command, ground, h))
        except NpcSdkError as e:
            self.log(str(e), Fmi2Status.error)
            return False
        self._time = t + h
        return True
