"""Controllers: the PID baseline (Appendix A) and the shared controller interface."""

from uavland_jax.control.base import Controller, pid_controller
from uavland_jax.control.pid import TABLE_A1, PIDGains, PIDState, gains_table, pid_init, pid_velocity

__all__ = ["Controller", "PIDGains", "PIDState", "TABLE_A1", "gains_table", "pid_controller", "pid_init", "pid_velocity"]
