"""Frozen configuration loaded once from ``calibration/robot.toml`` and ``calibration/twin.toml``.

Every check happens here, before any backend is opened, and every error names the file, the key
path, the value and what is allowed. See ``docs/architecture.md`` for the meaning of each key.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from salamander_rt.config_daemon import DaemonConfig, SafetyConfig, load_daemon, load_safety
from salamander_rt.errors import ConfigError
from salamander_rt.servos.specs import PROTOCOL1_FORBIDDEN_ID, SERVO_MODELS, ServoModelSpec
from salamander_rt.tomlreader import Table

LEGS = ("LF", "RF", "LH", "RH")
"""Leg names: left/right, fore/hind."""

LEG_JOINT_KINDS = ("protraction", "elevation")
SPINE_JOINT = "spine"
JOINT_NAMES = (*(f"{leg}_{kind}" for leg in LEGS for kind in LEG_JOINT_KINDS), SPINE_JOINT)
"""The nine joints the robot has; ``robot.toml`` must list each exactly once (any order)."""

DEFAULT_CALIBRATION_DIR = Path("calibration")
"""Looked up in the working directory first, then beside the installed package (a source checkout)."""

CHECKOUT_CALIBRATION_DIR = Path(__file__).resolve().parents[1] / "calibration"


@dataclass(frozen=True)
class BusConfig:
    """One serial port (a U2D2) and what may share it."""

    name: str
    port: str
    baud: int
    mixed_protocols: bool


@dataclass(frozen=True)
class JointConfig:
    """One row of the joint table."""

    name: str
    servo: ServoModelSpec
    bus: str
    servo_id: int
    sign: int
    zero_offset_rad: float
    min_rad: float
    max_rad: float
    rest_rad: float


@dataclass(frozen=True)
class GaitConfig:
    """Hildebrand gait defaults (see :mod:`salamander_rt.control.gait`)."""

    frequency_hz: float
    duty_factor: float
    phase_offset: float
    protraction_amplitude_rad: float
    protraction_bias_rad: float
    elevation_amplitude_rad: float
    stance_elevation_rad: float
    settle_s: float
    ramp_in_s: float
    stop_ramp_s: float


@dataclass(frozen=True)
class SineSpineConfig:
    """The phase-locked sinusoidal spine baseline."""

    amplitude_rad: float
    phase_lag: float


@dataclass(frozen=True)
class DynamixelConfig:
    """How the ``dynamixel`` backend arms and runs the bus (``[dynamixel]`` in robot.toml)."""

    latency_timer_max_ms: float = 1.0
    latency_timer_action: str = "refuse"
    return_delay_time_us: int = 0
    status_return_level: int = 1
    torque_limit: float = 1.0
    stale_budget_ticks: int = 5
    read_budget_fraction: float = 0.6
    health_poll_every_ticks: int = 10


@dataclass(frozen=True)
class RobotConfig:
    """Everything in ``robot.toml``."""

    source: Path
    name: str
    control_rate_hz: float
    buses: tuple[BusConfig, ...]
    joints: tuple[JointConfig, ...]
    gait: GaitConfig
    sine_spine: SineSpineConfig
    dynamixel: DynamixelConfig = DynamixelConfig()
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    daemon: DaemonConfig = field(default_factory=DaemonConfig)

    @property
    def control_period_s(self) -> float:
        return 1.0 / self.control_rate_hz

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(joint.name for joint in self.joints)


@dataclass(frozen=True)
class ServoTwinParams:
    """How the twin models one servo model (see :mod:`salamander_rt.sim.servo_model`)."""

    supply_v: float
    p_gain: int
    armature_kgm2: float
    frictionloss_nm: float


@dataclass(frozen=True)
class TwinConfig:
    """Everything in ``twin.toml``: the twin's physical parameters."""

    source: Path
    timestep_s: float
    segment_length_m: float
    segment_width_m: float
    segment_height_m: float
    segment_mass_kg: float
    spine_gap_m: float
    girdle_offset_m: float
    upper_leg_length_m: float
    lower_leg_lateral_m: float
    lower_leg_drop_m: float
    foot_radius_m: float
    leg_link_mass_kg: float
    foot_friction: float
    floor_friction: float
    servos: dict[str, ServoTwinParams]
    target_distance_m: float
    target_radius_m: float


@dataclass(frozen=True)
class Calibration:
    """The robot description and the twin's parameters, loaded together."""

    robot: RobotConfig
    twin: TwinConfig


FACTORY_ID = 1
"""Every new XL-320 and AX-12A answers as id 1."""


def provisioning_order(robot: RobotConfig) -> tuple[str, ...]:
    """Joints in the order to add their servos to the chain one at a time: table order, the joint
    whose id is the factory id last (until then a new servo and it would share id 1)."""
    names = [j.name for j in robot.joints if j.servo_id != FACTORY_ID]
    return (*names, *(j.name for j in robot.joints if j.servo_id == FACTORY_ID))


def resolve_calibration_paths(path: Path | str | None) -> tuple[Path, Path]:
    """``--config`` takes the calibration folder or a ``robot.toml`` with its ``twin.toml`` beside it."""
    if path is None:
        candidates = (DEFAULT_CALIBRATION_DIR, CHECKOUT_CALIBRATION_DIR)
        found = next((c for c in candidates if (c / "robot.toml").is_file()), None)
        if found is None:
            tried = " and ".join(str(c) for c in candidates)
            raise ConfigError(tried, "<path>", "no robot.toml found; pass --config with the calibration folder")
        base = found
    else:
        base = Path(path)
    if base.is_dir():
        return base / "robot.toml", base / "twin.toml"
    if base.suffix == ".toml":
        return base, base.with_name("twin.toml")
    raise ConfigError(str(base), "<path>", "not found; pass the calibration folder or a robot.toml file")


def load_calibration(path: Path | str | None = None) -> Calibration:
    """Load and validate both files; raises :class:`ConfigError` naming the first bad key."""
    robot_file, twin_file = resolve_calibration_paths(path)
    return Calibration(robot=load_robot(robot_file), twin=load_twin(twin_file))


def load_robot(file: Path) -> RobotConfig:
    root = Table.load(file)
    robot = root.table("robot")
    name = robot.string("name")
    rate = robot.number("control_rate_hz", minimum=1.0, maximum=1000.0)
    robot.finish()
    buses = _load_buses(root)
    joints = _load_joints(root, {bus.name: bus for bus in buses})
    gait = _load_gait(root.table("gait"))
    spine = root.optional_table("spine")
    sine = spine.optional_table("sine")
    sine_spine = SineSpineConfig(
        amplitude_rad=sine.number("amplitude_rad", 0.3, minimum=0.0, maximum=1.5),
        phase_lag=sine.number("phase_lag", 0.0, minimum=0.0, maximum=1.0),
    )
    sine.finish()
    spine.finish()
    dynamixel = _load_dynamixel(root.optional_table("dynamixel"))
    safety = load_safety(root.optional_table("safety"))
    daemon = load_daemon(root.optional_table("daemon"))
    root.finish()
    return RobotConfig(file, name, rate, buses, joints, gait, sine_spine, dynamixel, safety, daemon)


def _load_dynamixel(table: Table) -> DynamixelConfig:
    config = DynamixelConfig(
        latency_timer_max_ms=table.number("latency_timer_max_ms", 1.0, minimum=0.0, maximum=255.0),
        latency_timer_action=table.string("latency_timer_action", "refuse", choices=("refuse", "warn")),
        return_delay_time_us=table.integer("return_delay_time_us", 0, minimum=0, maximum=508),
        status_return_level=table.integer("status_return_level", 1, minimum=1, maximum=2),
        torque_limit=table.number("torque_limit", 1.0, exclusive_minimum=0.0, maximum=1.0),
        stale_budget_ticks=table.integer("stale_budget_ticks", 5, minimum=0, maximum=1000),
        read_budget_fraction=table.number("read_budget_fraction", 0.6, exclusive_minimum=0.0, maximum=1.0),
        health_poll_every_ticks=table.integer("health_poll_every_ticks", 10, minimum=1, maximum=10000),
    )
    table.finish()
    return config


def _load_buses(root: Table) -> tuple[BusConfig, ...]:
    buses = []
    for name, table in root.table("buses").child_tables():
        buses.append(
            BusConfig(
                name=name,
                port=table.string("port"),
                baud=table.integer("baud", 1_000_000, minimum=9600, maximum=4_500_000),
                mixed_protocols=table.boolean("mixed_protocols", True),
            )
        )
        table.finish()
    if not buses:
        raise root.error("buses", "no bus defined; add a [buses.<name>] table with a port")
    return tuple(buses)


def _load_joints(root: Table, buses: dict[str, BusConfig]) -> tuple[JointConfig, ...]:
    joints: list[JointConfig] = []
    seen_names: dict[str, str] = {}
    seen_ids: dict[tuple[str, int], str] = {}
    protocols_on_bus: dict[str, dict[int, str]] = {}
    for table in root.tables("joints"):
        name = table.string("name", choices=JOINT_NAMES)
        if name in seen_names:
            raise table.error("name", f"{name!r} is listed twice (first at {seen_names[name]}); list each joint once")
        seen_names[name] = table.key("name")
        model_name = table.string("servo", choices=tuple(SERVO_MODELS))
        servo = SERVO_MODELS[model_name]
        bus = table.string("bus", choices=tuple(buses))
        servo_id = table.integer("id", minimum=0, maximum=servo.max_id)
        if servo.protocol == 1 and servo_id == PROTOCOL1_FORBIDDEN_ID:
            raise table.error(
                "id",
                f"{servo_id} is not allowed for an {servo.name}: a Protocol 2.0 header reads as ID 253 to "
                "Protocol 1.0 devices; choose another id (0–252)",
            )
        if (bus, servo_id) in seen_ids:
            raise table.error(
                "id", f"{servo_id} is a duplicate servo id on bus {bus!r} (also {seen_ids[bus, servo_id]})"
            )
        seen_ids[bus, servo_id] = name
        protocols = protocols_on_bus.setdefault(bus, {})
        protocols.setdefault(servo.protocol, name)
        if len(protocols) > 1 and not buses[bus].mixed_protocols:
            other = next(joint for proto, joint in protocols.items() if proto != servo.protocol)
            raise table.error(
                "bus",
                f"{bus!r} carries Protocol {servo.protocol} ({name}, {servo.name}) and another protocol ({other}) "
                f"but buses.{bus}.mixed_protocols = false; put them on separate buses or allow mixing",
            )
        sign = table.integer("sign", minimum=-1, maximum=1)
        if sign == 0:
            raise table.error("sign", "0 is not allowed; allowed: 1 or -1")
        joint = JointConfig(
            name=name,
            servo=servo,
            bus=bus,
            servo_id=servo_id,
            sign=sign,
            zero_offset_rad=table.number("zero_offset_rad", 0.0, minimum=-2.6, maximum=2.6),
            min_rad=table.number("min_rad", minimum=-2.6, maximum=2.6),
            max_rad=table.number("max_rad", minimum=-2.6, maximum=2.6),
            rest_rad=table.number("rest_rad", 0.0),
        )
        if not joint.min_rad < joint.max_rad:
            raise table.error("max_rad", f"{joint.max_rad!r} must be greater than min_rad = {joint.min_rad!r}")
        if not joint.min_rad <= joint.rest_rad <= joint.max_rad:
            raise table.error(
                "rest_rad",
                f"{joint.rest_rad!r} is out of range; allowed: min_rad to max_rad ({joint.min_rad} to {joint.max_rad})",
            )
        table.finish()
        joints.append(joint)
    missing = [name for name in JOINT_NAMES if name not in seen_names]
    if missing:
        raise root.error(
            "joints", f"missing joint(s) {', '.join(missing)}; the table must list all of {', '.join(JOINT_NAMES)}"
        )
    return tuple(joints)


def _load_gait(table: Table) -> GaitConfig:
    gait = GaitConfig(
        frequency_hz=table.number("frequency_hz", exclusive_minimum=0.0, maximum=5.0),
        duty_factor=table.number("duty_factor", 0.75, exclusive_minimum=0.5, maximum=0.95),
        phase_offset=table.number("phase_offset", 0.25, minimum=0.0, maximum=1.0),
        protraction_amplitude_rad=table.number("protraction_amplitude_rad", minimum=0.0, maximum=1.2),
        protraction_bias_rad=table.number("protraction_bias_rad", 0.0, minimum=-0.6, maximum=0.6),
        elevation_amplitude_rad=table.number("elevation_amplitude_rad", minimum=0.0, maximum=1.2),
        stance_elevation_rad=table.number("stance_elevation_rad", 0.0, minimum=-0.6, maximum=0.6),
        settle_s=table.number("settle_s", 0.5, minimum=0.0, maximum=10.0),
        ramp_in_s=table.number("ramp_in_s", 1.0, minimum=0.0, maximum=10.0),
        stop_ramp_s=table.number("stop_ramp_s", 0.5, minimum=0.0, maximum=10.0),
    )
    table.finish()
    return gait


def load_twin(file: Path) -> TwinConfig:
    root = Table.load(file)
    physics = root.table("physics")
    body = root.table("body")
    leg = root.table("leg")
    contact = root.table("contact")
    target = root.table("target")
    servos_table = root.table("servos")
    servos = {}
    for name, table in servos_table.child_tables():
        if name not in SERVO_MODELS:
            raise servos_table.error(name, f"unknown servo model; allowed: {', '.join(SERVO_MODELS)}")
        servos[name] = ServoTwinParams(
            supply_v=table.number("supply_v", exclusive_minimum=0.0, maximum=14.0),
            p_gain=table.integer("p_gain", 32, minimum=1, maximum=254),
            armature_kgm2=table.number("armature_kgm2", minimum=0.0, maximum=0.1),
            frictionloss_nm=table.number("frictionloss_nm", 0.0, minimum=0.0, maximum=1.0),
        )
        table.finish()
    for name in SERVO_MODELS:
        if name not in servos:
            raise servos_table.error(name, "missing table; every servo model needs its twin parameters")
    twin = TwinConfig(
        source=file,
        timestep_s=physics.number("timestep_s", exclusive_minimum=0.0, maximum=0.01),
        segment_length_m=body.number("segment_length_m", exclusive_minimum=0.0, maximum=0.5),
        segment_width_m=body.number("segment_width_m", exclusive_minimum=0.0, maximum=0.5),
        segment_height_m=body.number("segment_height_m", exclusive_minimum=0.0, maximum=0.2),
        segment_mass_kg=body.number("segment_mass_kg", exclusive_minimum=0.0, maximum=5.0),
        spine_gap_m=body.number("spine_gap_m", minimum=0.0, maximum=0.2),
        girdle_offset_m=body.number("girdle_offset_m", minimum=0.0, maximum=0.25),
        upper_leg_length_m=leg.number("upper_length_m", exclusive_minimum=0.0, maximum=0.3),
        lower_leg_lateral_m=leg.number("lower_lateral_m", minimum=0.0, maximum=0.3),
        lower_leg_drop_m=leg.number("lower_drop_m", exclusive_minimum=0.0, maximum=0.3),
        foot_radius_m=leg.number("foot_radius_m", exclusive_minimum=0.0, maximum=0.05),
        leg_link_mass_kg=leg.number("link_mass_kg", exclusive_minimum=0.0, maximum=1.0),
        foot_friction=contact.number("foot_friction", exclusive_minimum=0.0, maximum=3.0),
        floor_friction=contact.number("floor_friction", exclusive_minimum=0.0, maximum=3.0),
        servos=servos,
        target_distance_m=target.number("distance_m", 2.0, exclusive_minimum=0.0, maximum=100.0),
        target_radius_m=target.number("radius_m", 0.04, exclusive_minimum=0.0, maximum=1.0),
    )
    for table in (physics, body, leg, contact, target, servos_table, root):
        table.finish()
    return twin
