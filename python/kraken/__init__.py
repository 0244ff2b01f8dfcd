"""The Kraken robot-arm stack from Python.

- :class:`Robot`: the rigid-body model (URDF or built-in) and its algorithms (RNEA, base
  wrench, regressors, mass matrix, gravity, forward kinematics, Jacobian), for one state or
  a stack of states, computed in Rust with the GIL released.
- :class:`Identification` and :func:`identify`: identified models (``host-cli identify``'s
  results, or fits from arrays) and their predictions of the sensor and joint torques.
- :func:`read_mcap`: a Kraken MCAP log as numpy arrays per topic; :data:`SAMPLE_FIELDS`
  says where each field of the controller's telemetry sample is in it, with its unit.
- :class:`Controller`: the 500 Hz control cycle stepped from Python (sim-in-the-loop).
- :class:`SimArm`: the project's simulated arm, steppable.
- :class:`KrakenError` (a ``ValueError``) for bad input; :class:`CommandRefused` for a
  controller command refused in its phase.

Frames and units follow docs/ARCHITECTURE.md: the base frame is the force/torque sensor
frame, wrenches are ``[Fx, Fy, Fz, Mx, My, Mz]`` (N, N·m) about the frame origin,
Jacobian rows ``[v; w]`` in the base frame, SI units throughout.
"""

from ._kraken import (
    SAMPLE_FIELDS,
    CommandRefused,
    Controller,
    Identification,
    KrakenError,
    Robot,
    SimArm,
    __version__,
    identify,
    read_mcap,
)

__all__ = [
    "SAMPLE_FIELDS",
    "CommandRefused",
    "Controller",
    "Identification",
    "KrakenError",
    "Robot",
    "SimArm",
    "identify",
    "read_mcap",
]
