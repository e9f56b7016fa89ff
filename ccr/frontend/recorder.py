"""The recording context: what a running script has said so far.

State lives in a :class:`Recorder` held by a ``ContextVar``, so two compilations in one process
(or two threads) never see each other's robots.
"""

from __future__ import annotations

import contextlib
import contextvars
from collections.abc import Iterator
from dataclasses import dataclass, field

from ccr.diagnostics import Diagnostic, ScriptError, SrcLoc, warning
from ccr.frontend.srcloc import user_srcloc
from ccr.frontend.units import SpeedConstant
from ccr.ir import (
    Color,
    ForbiddenArea,
    Instruction,
    Pose,
    ReferencePoint,
    RobotDecl,
    RobotType,
    Scene,
    Script,
    SpeedSettings,
    Sync,
)

SpeedValue = float | SpeedConstant


class Robot:
    """A robot as the script refers to it (``nille = robot("Nille", color(255, 128, 128))``)."""

    __slots__ = ("_recorder", "color", "name", "src", "type")

    def __init__(
        self, name: str, color: Color, rtype: RobotType, src: SrcLoc | None, recorder: Recorder
    ) -> None:
        self.name = name
        self.color = color
        self.type = rtype
        self.src = src
        self._recorder = recorder

    @property
    def recorder(self) -> Recorder:
        """The recording this robot belongs to."""
        return self._recorder

    def __repr__(self) -> str:
        return f"robot({self.name!r})"


@dataclass
class _RobotState:
    robot: Robot
    initial_pose: Pose | None = None
    initial_src: SrcLoc | None = None
    moved: bool = False


@dataclass
class _Setting:
    value: SpeedValue
    src: SrcLoc | None


@dataclass
class Recorder:
    """Everything recorded while one script runs."""

    source: str
    scene: Scene | None = None
    robots: dict[str, _RobotState] = field(default_factory=dict)
    events: list[Instruction | Sync] = field(default_factory=list)
    forbidden_areas: list[ForbiddenArea] = field(default_factory=list)
    reference_points: list[ReferencePoint] = field(default_factory=list)
    grid: bool = False
    diagnostics: list[Diagnostic] = field(default_factory=list)
    # Speed settings: the latest global one, and per-robot ones newer than it.
    global_speed: dict[str, _Setting] = field(default_factory=dict)
    robot_speed: dict[str, dict[str, _Setting]] = field(default_factory=dict)
    _clamp_warned: set[tuple[str, str, int]] = field(default_factory=set)

    # --- queries used by the vocabulary ---------------------------------------------------

    def require_scene(self, what: str) -> Scene:
        """The declared scene, or an error at the user's line naming ``what`` needed it."""
        if self.scene is None:
            raise ScriptError(
                f"{what} is used before the scene is declared; "
                "start the script with scene(width=..., depth=...)",
                user_srcloc(),
            )
        return self.scene

    def state_of(self, robot: Robot, instruction: str) -> _RobotState:
        """The robot's recording state; rejects robots of another recording."""
        state = self.robots.get(robot.name)
        if state is None or state.robot is not robot:
            raise ScriptError(
                f"{instruction}: robot {robot.name!r} does not belong to this script "
                "(create robots with robot(...) in the script that moves them)",
                user_srcloc(),
            )
        return state

    def speed_settings(self, robot: Robot, src: SrcLoc | None) -> SpeedSettings:
        """The limits in force for ``robot`` now, resolved and clamped to its type."""
        rtype = robot.type
        spec = {
            "maxSpeed": ("max_speed", rtype.std_speed, rtype.max_speed, "m/s"),
            "acceleration": ("max_acceleration", rtype.std_acceleration, rtype.max_acceleration, "m/s²"),
            "deceleration": ("max_deceleration", rtype.std_deceleration, rtype.max_acceleration, "m/s²"),
        }
        values: dict[str, float] = {}
        for quantity, (_, std, top, unit) in spec.items():
            setting = self.robot_speed.get(robot.name, {}).get(quantity) or self.global_speed.get(quantity)
            if setting is None:
                values[quantity] = std
                continue
            value = setting.value
            if isinstance(value, SpeedConstant):
                values[quantity] = top if value.name == "max" else std
                continue
            if value > top * (1 + 1e-9):
                key = (robot.name, quantity, id(setting))
                if key not in self._clamp_warned:
                    self._clamp_warned.add(key)
                    self.diagnostics.append(
                        warning(
                            "limit",
                            f"{quantity}({value:g}) asks {robot.name} for {value:g} {unit}, but "
                            f"its type {rtype.name!r} can do at most {top:.3g} {unit}; "
                            f"using {top:.3g} {unit} (write {quantity}(max) to say so)",
                            setting.src or src,
                            robots=(robot.name,),
                        )
                    )
                values[quantity] = top
            else:
                values[quantity] = value
        return SpeedSettings(values["maxSpeed"], values["acceleration"], values["deceleration"])

    def to_script(self) -> Script:
        """Freeze the recording; checks that hold only for a whole script."""
        if self.scene is None:
            raise ScriptError(
                "the script declares no scene; start it with scene(width=..., depth=...) "
                "and then create robots with robot(...)",
                SrcLoc(self.source, 1),
            )
        decls: list[RobotDecl] = []
        for state in self.robots.values():
            if state.initial_pose is None:
                raise ScriptError(
                    f"robot {state.robot.name!r} is never placed on the stage; "
                    f"give it a start with initialPose({_var(state.robot)}, x, y, heading)",
                    state.robot.src,
                )
            decls.append(
                RobotDecl(
                    state.robot.name,
                    state.robot.color,
                    state.robot.type,
                    state.initial_pose,
                    state.robot.src,
                    state.initial_src,
                )
            )
        scene = Scene(
            self.scene.width,
            self.scene.depth,
            self.grid,
            tuple(self.forbidden_areas),
            tuple(self.reference_points),
            self.scene.src,
        )
        return Script(self.source, scene, tuple(decls), tuple(self.events), tuple(self.diagnostics))


def _var(robot: Robot) -> str:
    return robot.name.lower() if robot.name.isidentifier() else "robot"


_current: contextvars.ContextVar[Recorder | None] = contextvars.ContextVar("ccr_recorder", default=None)


def current() -> Recorder:
    """The recorder of the script being run, or an error if no script is being recorded."""
    rec = _current.get()
    if rec is None:
        raise ScriptError(
            "CCRScript instructions only work while CCR runs a script: use `ccr compile show.py` "
            "or ccr.compile_file('show.py')",
            user_srcloc(),
        )
    return rec


@contextlib.contextmanager
def recording(source: str) -> Iterator[Recorder]:
    """A fresh recording context for one script run."""
    rec = Recorder(source=source)
    token = _current.set(rec)
    try:
        yield rec
    finally:
        _current.reset(token)

