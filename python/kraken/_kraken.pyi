"""Type stubs of the extension module ``kraken._kraken`` (re-exported by ``kraken``)."""

from collections.abc import Sequence
from os import PathLike
from typing import Any, Literal, TypeAlias

import numpy as np
import numpy.typing as npt

ArrayF64: TypeAlias = npt.NDArray[np.float64]
ArrayLike: TypeAlias = npt.ArrayLike
Mode: TypeAlias = Literal["position", "joint_admittance", "cartesian_admittance", "impedance"]
Phase: TypeAlias = Literal["init", "tare", "ready", "running", "fault"]
Interaction: TypeAlias = Literal["tool", "contact"]
Axis: TypeAlias = Literal["translation", "x", "y", "z", "rx", "ry", "rz", "rotation", "null"]

__version__: str
"""The workspace version (the same as ``host-cli --version`` and ``kraken-ctl --version``)."""

class KrakenError(ValueError):
    """Bad input to kraken: a wrong shape, a NaN, a bad URDF, a corrupt log, a bad setting."""

class CommandRefused(KrakenError):
    """The controller refused a command (not allowed in its phase, or out of range); nothing changed."""

class Robot:
    """A serial arm: joints, links and tool, from a URDF file or a built-in model.

    Every dynamics method takes joint vectors of shape ``(n,)`` for one state, or ``(N, n)``
    for ``N`` states (all inputs the same shape), and returns one result or the ``N``
    results stacked along a new first axis. Inputs must be finite. Raises
    :class:`KrakenError` for a wrong shape or a NaN / infinite value.
    """

    @staticmethod
    def from_urdf(path: str | PathLike[str], *, tip_link: str | None = None) -> Robot:
        """A robot from a URDF file (revolute, continuous, prismatic, fixed joints; fixed
        links are merged). The tool (forward kinematics, Jacobian) is ``tip_link``, by
        default the chain's leaf link (a flange, ``tool0``: fixed links included) when it is
        unique, else the last moving link. :class:`KrakenError` for a bad URDF,
        ``FileNotFoundError`` if missing."""
    @staticmethod
    def from_urdf_string(xml: str, *, tip_link: str | None = None) -> Robot:
        """A robot from URDF text."""
    @staticmethod
    def builtin(name: str) -> Robot:
        """A built-in model: ``"lab_2dof"`` (the thesis' lab arm) or ``"kraken_7dof"``."""
    @staticmethod
    def builtin_names() -> list[str]:
        """Names of the built-in models."""
    def with_gravity(self, gravity: ArrayLike) -> Robot:
        """The same robot under another gravity (base frame, m/s², shape (3,))."""
    @property
    def gravity_vector(self) -> ArrayF64:
        """Gravity the dynamics assume (base frame, m/s²); default ``(0, 0, -9.80665)``."""
    @property
    def dof(self) -> int:
        """Number of joints ``n``."""
    @property
    def joint_names(self) -> list[str]:
        """Joint names, base first."""
    @property
    def link_names(self) -> list[str]:
        """Link names, base first (link i is moved by joint i)."""
    @property
    def total_mass(self) -> float:
        """Total mass of the links (kg)."""
    def position_limits(self) -> tuple[ArrayF64, ArrayF64]:
        """Lower and upper joint limits, each shape (n,)."""
    def parameters(self) -> ArrayF64:
        """Standard parameters, shape (10 n,): per link ``[m, m cx, m cy, m cz, Ixx, Ixy,
        Ixz, Iyy, Iyz, Izz]``, link frame, inertia about the link origin."""
    def to_urdf(self, robot_name: str = "kraken") -> str:
        """The model as URDF (same joints, dynamics and tool; URDF link frames at the joints)."""
    def rnea(self, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike) -> ArrayF64:
        """Joint torques (N·m) of the recursive Newton-Euler algorithm: (n,) or (N, n)."""
    def base_wrench(self, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike) -> ArrayF64:
        """The wrench the base exerts on the arm, base frame, about its origin,
        ``[Fx, Fy, Fz, Mx, My, Mz]``: (6,) or (N, 6). At rest ``+m g`` upward."""
    def regressor(self, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike) -> ArrayF64:
        """Joint-torque regressor, ``rnea == regressor @ parameters()``: (n, 10n) or (N, n, 10n)."""
    def base_regressor(self, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike) -> ArrayF64:
        """Base-wrench regressor, ``base_wrench == base_regressor @ parameters()``:
        (6, 10n) or (N, 6, 10n)."""
    def submerged(self, density: float, hydro: str | PathLike[str] | None = None) -> Robot:
        """The same robot in water of ``density`` (kg/m³; 1000 fresh, 1025 sea): each link's
        buoyancy, added mass and drag from its surface (strip theory), then the entries of the
        ``kraken-hydro/1`` sidecar file ``hydro``. Every dynamics method of the result
        includes them. Raises :class:`KrakenError` for an impossible density or file."""
    @property
    def water_density(self) -> float | None:
        """The water's density (kg/m³), ``None`` in air."""
    def hydro_parameters(self) -> ArrayF64:
        """Water parameters per link ``[rho V, rho V c_b (3), added-mass upper triangle (21)]``:
        (25n,); zero in air."""
    def hydro_base_regressor(self, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike) -> ArrayF64:
        """Water regressor of the base wrench: in water, ``base_wrench`` less the same robot's
        in air is ``hydro_base_regressor @ hydro_parameters()`` plus the drag: (6, 25n) or
        (N, 6, 25n)."""
    def mass_matrix(self, q: ArrayLike) -> ArrayF64:
        """Joint-space mass matrix: (n, n) or (N, n, n)."""
    def gravity(self, q: ArrayLike) -> ArrayF64:
        """Gravity torques ``g(q)`` (N·m): (n,) or (N, n)."""
    def forward_kinematics(self, q: ArrayLike) -> ArrayF64:
        """Pose of the tool in the base frame, 4x4 homogeneous: (4, 4) or (N, 4, 4)."""
    def link_poses(self, q: ArrayLike) -> ArrayF64:
        """Pose of every link frame in the base frame, 4x4 homogeneous in joint order:
        (n, 4, 4) or (N, n, 4, 4)."""
    def jacobian(self, q: ArrayLike) -> ArrayF64:
        """Geometric Jacobian of the tool origin, rows ``[vx, vy, vz, wx, wy, wz]`` in the
        base frame: (6, n) or (N, 6, n)."""
    def locate_contact(
        self,
        q: ArrayLike,
        wrench: ArrayLike,
        tau_ext: ArrayLike | None = None,
        *,
        min_force: float = 1.0,
        max_miss: float = 0.03,
    ) -> dict[str, npt.NDArray[Any]]:
        """Where a single point contact with a pure force touches the arm, from the
        external wrench on the arm (base frame about its origin, ``[F; M]``: (6,) or
        (N, 6)) at ``q`` ((n,) or (N, n)), and the external joint torques ``tau_ext`` when
        known (shape of ``q``). The surface: the built-in model's, or the URDF's
        ``<collision>`` elements (meshes by their bounding capsule).

        A dict of arrays, per state: ``state`` (0 located, 1 no force, 2 not a point
        force, 3 the line misses the arm), ``located``, ``link`` (0-based, -1 when not
        located), ``point``, ``normal``, ``force`` (base frame, 3 each), ``line_moment``,
        ``miss``, ``torque_residual`` (NaN without torques), ``next_candidate``,
        ``candidates``, ``ambiguous``. Without torques the first entry along the force is
        chosen; a line through two links is flagged ``ambiguous``. The point is on the line
        of action; a line that passes within ``max_miss`` of the arm without entering it
        is located at its point nearest the surface, ``miss`` from it (the surface point is
        ``point - miss * normal``)."""

class Identification:
    """An identification result (``host-cli identify``'s RESULT.json, or :func:`identify`):
    base parameters with their definitions and standard deviations, the sensor offset, fit
    statistics, and the identified model's predictions (through the RNEA of the equivalent
    full parameter vector)."""

    @staticmethod
    def load(path: str | PathLike[str], robot: Robot | None = None) -> Identification:
        """Load a result file. The arm is the built-in model or URDF named in the file unless
        ``robot`` is given. :class:`KrakenError` for a bad file or another arm's result,
        ``FileNotFoundError`` if missing."""
    def predict_base_wrench(self, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike) -> ArrayF64:
        """The sensor reading predicted (load on the sensor, sensor frame, with the
        identified offset; a result fitted through a sensor mounting, ``host-cli identify
        --sensor``, predicts in the base frame and turns it into the sensor's), shape (6,)
        or (N, 6)."""
    def predict_joint_torques(self, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike) -> ArrayF64:
        """Joint torques predicted (rigid body, plus friction and rotor inertia when fitted),
        shape (n,) or (N, n)."""
    @property
    def base_parameters(self) -> dict[str, Any]:
        """``{"name": list[str], "definition": list[str], "value": (p,), "std": (p,),
        "relative_std_percent": (p,)}``."""
    @property
    def parameters(self) -> ArrayF64:
        """The equivalent full parameter vector (names in :attr:`parameter_names`)."""
    @property
    def parameter_names(self) -> list[str]:
        """``m_1`` .. ``Izz_n``, then ``fv_j, fc_j, Ia_j`` if fitted, then ``offset_Fx`` .. ``offset_Mz``."""
    @property
    def offset(self) -> ArrayF64:
        """The sensor offset, shape (6,) (zeros if not estimated)."""
    @property
    def condition_number(self) -> float:
        """Condition number of the weighted base regressor."""
    @property
    def condition_number_scaled(self) -> float:
        """The same with unit-norm columns (unit free; what ``max_condition`` bounds)."""
    @property
    def cutoff_hz(self) -> float:
        """The low-pass cut-off the fit used (Hz)."""
    @property
    def robot(self) -> Robot:
        """The arm with the identified parameters."""
    def save(self, path: str | PathLike[str]) -> None:
        """Write the result as ``host-cli identify`` does (JSON)."""
    def to_json(self) -> str:
        """The result as JSON text."""

def identify(
    robot: Robot,
    t: ArrayLike,
    q: ArrayLike,
    wrench: ArrayLike,
    effort: ArrayLike | None = None,
    *,
    cutoff_hz: float | None = None,
    offset: bool = True,
    max_condition: float = 1e5,
    model: str = "python",
    coulomb_band: float = 0.01,
) -> Identification:
    """Identify ``robot`` from arrays: times ``t`` (N,), positions ``q`` (N, n), sensor
    readings ``wrench`` (N, 6; load on the sensor, sensor frame), optionally joint torques
    ``effort`` (N, n). ``coulomb_band`` (rad/s): the velocity band of the Coulomb friction
    term of the torque rows, ``fc tanh(qd / band)`` (0: the ideal sign), as ``host-cli
    identify --coulomb-band``. :class:`KrakenError` if the data are too short, not exciting
    enough, or malformed."""

SAMPLE_FIELDS: tuple[dict[str, Any], ...]
"""Every field of the controller's telemetry sample (``kraken_telemetry::SAMPLE_FIELDS``):
``{"name": str, "unit": str, "per_joint": bool, "log": [(topic, key), ...]}``, where
``read_mcap(path)[topic][key]`` holds it (``stamp_ns`` for the time; an empty ``log`` for
what the log implies, such as the joint count)."""

def read_mcap(path: str | PathLike[str]) -> dict[str, Any]:
    """Read a Kraken MCAP log (as written by kraken-ctl or ``host-cli record``).

    Returns a dict (``N`` messages per topic, ``n`` joints)::

        {
          "joint_names": list[str], "model": str, "base_frame": str, "sensor_frame": str,
          "truncated": bool,          # the file was cut short: only its intact chunks are here
          "truncation": str | None,   # why reading stopped, when truncated
          "gaps": {"first_cycle", "missing", "after_ns", "before_ns": (G,) uint64},
                                       # holes in the samples (cycles that never reached the log)
          "/joint_states":   {"t": (N,) s, "stamp_ns": (N,) uint64, "position": (N, n) rad,
                              "velocity": (N, n) rad/s, "effort": (N, n) N·m (commanded)},
          "/joint_commands": {"t", "stamp_ns", "position": (N, n), "effort": (N, n)},
          "/base_wrench":    {"t", "stamp_ns", "wrench": (N, 6), "frame_id": str},  # raw sensor reading
          "/external_wrench": {"t", "stamp_ns", "wrench": (N, 6), "frame_id": str}, # estimate, base frame
          "/kraken/cycle":   {"t", "stamp_ns", "cycle": (N,) uint64, "phase": (N,) uint8,
                              "mode": (N,) uint8, "stop": (N,) uint8 (0, 1, 2; 255 none),
                              "faults": (N,) uint32, "sensor_counter",
                              "soft_limited": (N,) uint32 (bit j: joint j at a soft limit),
                              "warnings": (N,) uint32 (bit 0: the log writer failed),
                              "wake_late_ns", "compute_ns", "period_ns", "overruns",
                              "spin_ns": (N,) uint32 (spin_ns: the hybrid wake's spin
                              before the deadline, 0 sleeping or in older logs),
                              "unexplained": (N,), "tool_force": (N, 3), "volts": (N, n),
                              "acceleration": (N, n), "contact_state": (N,) uint32,
                              "contact_link": (N,) int32, "contact_point": (N, 3),
                              "contact_force": (N, 3), "manipulability": (N,) (NaN in
                              logs written before the field), "gripper_width": (N,) m,
                              "gripper_force": (N,) N, "gripper_state": (N,) uint8 (0 none,
                              1 released, 2 moving, 3 gripping, 4 holding, 5 unreadable;
                              NaN, NaN, 0 in logs written before them),
                              "base_gravity", "base_angular_velocity",
                              "base_angular_acceleration", "base_linear_acceleration",
                              "water_velocity": (N, 3) base frame (the base motion the model
                              used; NaN in logs written before these fields),
                              "equilibrium": (N, 3) m (the Cartesian spring's rest point,
                              base frame; NaN without one), "applied_force": (N, 3) N (the
                              simulated world's force on the arm, base frame; NaN on a real
                              arm; both NaN in logs written before them)},
        }

    Wrenches are ``[Fx, Fy, Fz, Mx, My, Mz]``. A file that is not a Kraken MCAP log, or
    whose intact chunks do not decode, raises :class:`KrakenError`; a missing file
    ``FileNotFoundError``. A truncated file (a crash, a copy in progress) returns what is
    intact with ``"truncated": True`` (no warning is issued).
    """

class Controller:
    """The Kraken control cycle (``kraken-control``), stepped from Python.

    For sim-in-the-loop with any simulator: call :meth:`step` once per period ``dt`` with
    the simulator's time, joint angles and the wrench its base sensor measures; apply the
    returned torques. The cycle goes ``init -> tare -> ready`` by itself (the tare needs
    the arm at rest for ``tare_cycles`` cycles), then :meth:`start` a mode.

    Inside, the angles become encoder counts (``counts_per_rev`` per joint revolution,
    quantised like real encoders), the wrench a fresh sensor sample, and the volts the
    cycle writes to its drives come back as torques through the SC-610 / FHA-8C drive model
    (limits included). A NaN or infinite angle or wrench is not an exception: it is handed
    to the cycle as a failing device would, and the supervisor latches a fault.
    """

    def __init__(
        self,
        robot: Robot,
        *,
        dt: float = 0.002,
        kp: float | Sequence[float] | None = None,
        kd: float | Sequence[float] | None = None,
        gravity_compensation: bool = True,
        mass: float = 0.5,
        stiffness: float = 3.0,
        damping_ratio: float = 1.0,
        collision_force: float = 40.0,
        tare_cycles: int = 100,
        tare_settle_cycles: int = 50,
        counts_per_rev: float = 800000.0,
        interaction: Interaction = "tool",
        force_feedforward: float = 0.0,
    ) -> None:
        """Period ``dt`` (s); PD gains ``kp`` (N·m/rad, default 1500) and ``kd`` (N·m·s/rad,
        default 10), scalar or per joint; admittance ``mass`` (kg), ``stiffness`` (N/m),
        ``damping_ratio``; the collision reflex threshold (N); the robot's gravity. The
        tare discards ``tare_settle_cycles`` readings, then averages ``tare_cycles``. The
        cycle locates contacts on the robot's surface when it has one (``sample["contact_*"]``);
        ``interaction`` says where Cartesian admittance and impedance act: ``"tool"``, or
        ``"contact"`` (the located point; needs the surface). ``force_feedforward`` (0..=1)
        is the share of the load the admittance yields to that is fed forward to the motors
        as ``-J^T W``: at 1 the tool moves by the admittance's ``F / K`` alone, at 0 (the
        thesis' law) the position loop's own compliance ``J Kp^-1 J^T F`` adds to it."""
    def step(self, time: float, q: ArrayLike, measured_wrench: ArrayLike) -> ArrayF64:
        """One cycle. ``time`` (s) must increase; a call later than ``dt`` after its slot
        counts as a late cycle. ``q`` (rad, (n,)); ``measured_wrench`` (6,): the wrench the
        arm exerts on the base sensor (JR3 convention: minus the base wrench), sensor = base
        frame. Returns the joint torque commands (N·m, (n,)), zero while the drives are off."""
    def tare(self) -> None:
        """Re-tare (from ready or running). :class:`CommandRefused` otherwise."""
    def start(self, mode: Mode = "cartesian_admittance") -> None:
        """Start a mode from ready, holding the present position."""
    def stop(self) -> None:
        """Back to ready, holding the present position."""
    def move_to(self, q: ArrayLike, duration: float) -> None:
        """While running: a minimum-jerk move to ``q`` (rad) over ``duration`` s."""
    def set_admittance(
        self, mass: float, stiffness: float, damping_ratio: float, *, axis: Axis = "translation"
    ) -> None:
        """New admittance parameters, approached at a bounded rate: on the tool's
        translational axes (and the joint admittance) by default, or on ``axis`` (kg·m² and
        N·m/rad about ``rx``, ``ry``, ``rz`` or all of ``rotation``; arms of 6 joints or
        more, :class:`CommandRefused` otherwise), or the ``null`` space of an arm of more than
        6 joints (per joint: kg·m², N·m/rad)."""
    def set_impedance(self, stiffness: float, damping: float, *, axis: Axis = "translation") -> None:
        """New impedance stiffness (N/m) and damping (N·s/m), approached at a bounded rate;
        on ``axis`` as :meth:`set_admittance` (N·m/rad and N·m·s/rad about).
        :class:`CommandRefused` outside 0..5000 N/m, 0..500 N·s/m (0..500 N·m/rad,
        0..50 N·m·s/rad) or not finite."""
    def set_payload(self, mass: float, *, com: ArrayLike | None = None, radius: float = 0.0) -> None:
        """What the gripper holds from now on: ``mass`` (kg) centred at ``com`` (tool frame,
        m, default the tool point), a solid sphere of ``radius`` (m; 0 a point mass). The
        model's last link carries it, so the estimator does not read its weight as an
        external force: set it when the object is lifted, ``set_payload(0.0)`` when it is put
        down. :class:`CommandRefused` for a negative mass, more than the arm's rating (5 kg),
        a centre more than 0.5 m from the tool point, or a radius outside 0..=0.3 m."""
    @property
    def payload(self) -> tuple[float, ArrayF64, float]:
        """What the model carries besides its links: ``(mass, com, radius)``."""
    def set_interaction(self, point: Interaction) -> None:
        """Where Cartesian admittance and impedance act from now on: ``"tool"``, or
        ``"contact"`` (the arm yields where it is pushed, at the located point; a running
        mode switches without a jump). :class:`CommandRefused` for ``"contact"`` without a
        surface."""
    @property
    def interaction(self) -> Interaction:
        """Where Cartesian admittance and impedance act."""
    @property
    def anchor(self) -> tuple[int, ArrayF64]:
        """The point they act at in this run: ``(link, point)``, the point (m, (3,)) in the
        link's frame; the tool until a contact is located."""
    def clear_faults(self) -> None:
        """Clear latched faults (from fault: back to ready holding position)."""
    @property
    def dof(self) -> int:
        """Number of joints."""
    @property
    def phase(self) -> Phase:
        """Where the cycle is."""
    @property
    def mode(self) -> Mode | None:
        """The running mode, or None."""
    @property
    def faults(self) -> list[str]:
        """Names of the latched faults, e.g. ``["collision"]``."""
    @property
    def first_fault(self) -> tuple[str, int | None, float] | None:
        """The first latched fault: (name, joint or axis index, controller time s)."""
    @property
    def time(self) -> float:
        """Controller time (s)."""
    @property
    def volts(self) -> ArrayF64:
        """Drive commands in force (V), (n,)."""
    @property
    def drives_enabled(self) -> bool:
        """True while the cycle keeps the drives on."""
    @property
    def sample(self) -> dict[str, Any] | None:
        """The last cycle: ``time``, ``q``, ``qd``, ``qdd``, ``q_cmd``, ``torque_cmd``,
        ``volts``, ``wrench_raw``, ``wrench_ext`` (estimated external wrench, base frame),
        ``tool_force``, ``unexplained``, ``sensor_counter``, ``phase``, ``faults``, ``stop``
        (the stop category carried out in the fault phase, 0, 1 or 2; ``None`` otherwise),
        ``soft_limited`` (the joints, from 0, held at a soft limit this cycle),
        ``manipulability`` (of the tool's controlled directions at the measured joints: the
        product of their Jacobian's singular values, 0 at a singularity), ``contact_state``,
        ``contact_link``, ``contact_point``, ``contact_force`` (``None`` when not located),
        and the base motion the model used, base frame: ``base_gravity`` (m/s²),
        ``base_angular_velocity`` (rad/s), ``base_angular_acceleration`` (rad/s²),
        ``base_linear_acceleration`` (m/s², gravity not included), ``water_velocity`` (m/s,
        of the water relative to the base), and ``equilibrium`` (the Cartesian spring's rest
        point, base frame, m, under Cartesian admittance and impedance; ``None`` otherwise)."""

class SimArm:
    """The project's simulated arm (``kraken-hal`` sim): rigid-body plant, motors and
    drives, friction, and the JR3 model (bias, noise, filter cascade), integrated at
    8 kHz. Standard gravity along -z of the base."""

    def __init__(
        self,
        robot: Robot,
        *,
        q0: ArrayLike | None = None,
        seed: int = 1,
        friction: bool = True,
        noise: bool = True,
        filter: int = 1,
        brakes: bool = False,
        truth: str | dict[str, Any] | None = None,
    ) -> None:
        """At rest at ``q0`` (rad), drives off; ``filter`` is the JR3 stage read (0 to 6).
        With ``brakes``, fail-safe brakes lock the joints while the drives are off (a step
        without ``volts`` or ``torque``), as on the real arm; without, they are free.
        ``truth`` is what the plant's arm is against ``robot``: ``None`` or ``"nominal"``
        (the model itself), ``"perturbed"`` (every term, seed 1), or
        ``{"seed": int, "terms": [names]}`` with names from ``inertia``,
        ``joint_offsets``, ``mounting``, ``amplifier_gains``, ``friction``, ``cable``
        (kraken-hal ``sim::Truth``; default seed 1, every term)."""
    def step(self, dt: float, *, volts: ArrayLike | None = None, torque: ArrayLike | None = None) -> None:
        """Advance ``dt`` s with the drives commanded in ``volts`` or ``torque`` (N·m, via
        the drive model); neither switches the drives off."""
    @property
    def truth(self) -> dict[str, Any]:
        """What the plant's arm is against its model: ``seed``, ``terms`` (names on),
        ``masses`` (n,), ``coms`` (n, 3), ``inertias`` (n, 3, 3, about the centre of mass),
        ``joint_offsets`` (rad, added to the model's), ``amplifier_gains``,
        ``friction_scales`` (1: the model's), ``mounting`` (4x4: the sensor's true pose in
        its modelled one), ``cable`` (bool)."""
    def read_wrench(self) -> ArrayF64:
        """The JR3 reading, (6,): the load on the sensor (minus the base wrench), sensor frame."""
    def read_positions(self) -> ArrayF64:
        """Encoder angles (rad), (n,): the true angles quantised to counts."""
    def push(
        self,
        force: ArrayLike,
        *,
        link: int | None = None,
        point: ArrayLike | None = None,
        duration: float = ...,
        ramp: float = 0.0,
    ) -> None:
        """Push ``link`` (default the last) at ``point`` (link frame, m) with ``force``
        (base frame, N) from now for ``duration`` s (default forever). At most 4 at once."""
    def set_payload(self, mass: float, *, com: ArrayLike | None = None, radius: float = 0.0) -> None:
        """The simulated arm picks up an object (in place of any it held): ``mass`` (kg)
        centred at ``com`` (tool frame, m), a solid sphere of ``radius`` (m); its weight
        loads the joints and the base sensor from now on. ``set_payload(0.0)`` puts it down."""
    def clear_pushes(self) -> None:
        """Remove every push."""
    def set_state(self, q: ArrayLike, qd: ArrayLike) -> None:
        """Set the joint state (rad, rad/s)."""
    @property
    def brakes_engaged(self) -> bool:
        """True while the brakes lock the joints (``brakes=True``, drives off)."""
    @property
    def dof(self) -> int:
        """Number of joints."""
    @property
    def time(self) -> float:
        """Simulated time (s)."""
    @property
    def q(self) -> ArrayF64:
        """True joint positions (rad)."""
    @property
    def qd(self) -> ArrayF64:
        """True joint rates (rad/s)."""
    @property
    def qdd(self) -> ArrayF64:
        """True joint accelerations at the last internal step (rad/s²)."""
    @property
    def motor_torque(self) -> ArrayF64:
        """Motor torques the drives deliver (N·m)."""
    @property
    def base_wrench(self) -> ArrayF64:
        """True wrench the base exerts on the arm (base frame, about its origin), (6,)."""
    @property
    def tool_pose(self) -> ArrayF64:
        """Tool pose in the base frame (4x4) at the true joint positions."""
