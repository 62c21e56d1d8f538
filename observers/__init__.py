"""State observers and accelerometer compensation (design.md 2, 5). No fmpy, no master imports.

Per tick (the master):   obs = KalmanObserver(ObserverParams(...)); est = obs.step(t_ns, counts, vision)
                         det = SlipDetector(model, mount=...);     res = det.step(est, f_sensor)
Offline (cosim compare): run_observer(t_ns, counts, vision, params, vision_arrival_ns) -> arrays
"""

from observers.accel_compensation import (AccelCompensator, AccelMount, dcm_to_rpy, estimate_bias_at_rest,
                                          mount_dcm, rotation_angle_between, specific_force_body,
                                          specific_force_sensor)
from observers.kalman import (Estimate, KalmanObserver, ObserverParams, ObserverRun, SteadyStateDesign,
                              VisionSample, run_observer, steady_state_design)
from observers.noise_models import ObserverTuning, SensorModel, odometry_pose_var, vision_var
from observers.odometry import dead_reckon, double_difference
from observers.slip_detection import SlipDetector, SlipResult

__all__ = [
    "AccelCompensator", "AccelMount", "Estimate", "KalmanObserver", "ObserverParams", "ObserverRun",
    "ObserverTuning", "SensorModel", "SlipDetector", "SlipResult", "SteadyStateDesign", "VisionSample",
    "dcm_to_rpy", "dead_reckon", "double_difference", "estimate_bias_at_rest", "mount_dcm",
    "odometry_pose_var", "rotation_angle_between", "run_observer", "specific_force_body",
    "specific_force_sensor", "steady_state_design", "vision_var",
]
