"""Controllers: the PID baseline (Appendix A) and its Kalman-filtered variant, the hybrid policy's
perception (Kalman filter) and the shared controller interface."""

from uavland_jax.control.base import Controller, WithParams, pid_controller
from uavland_jax.control.hybrid import HybridStrategy, hybrid_controller
from uavland_jax.control.kalman import KalmanConfig, KalmanState
from uavland_jax.control.pid import TABLE_A1, PIDGains, PIDState, gains_table, pid_init, pid_velocity
from uavland_jax.control.pid_kf import pid_kf_controller

__all__ = [
    "Controller", "HybridStrategy", "KalmanConfig", "KalmanState", "PIDGains", "PIDState", "TABLE_A1", "gains_table",
    "WithParams", "hybrid_controller", "pid_controller", "pid_kf_controller", "pid_init", "pid_velocity",
]
