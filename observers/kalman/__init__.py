"""Kalman observer: 1 kHz encoder odometry fused with late, sometimes missing, 30 Hz vision poses.

Model, per axis x, y, phi (global frame), state (o, v, a, b):
    o        odometry pose: what the integrated encoders say
    v, a     its velocity and acceleration (white-jerk model): what the wheels say the body did
    b        odometry offset, o - p with p the true pose: accumulated slip and heading drift (random walk)
    o' = o + v dt + a dt^2/2 (+ jerk noise),  v' = v + a dt,  a' = a (+ jerk),  b' = b (+ walk)
Encoders measure o (noise: count quantization through T_out); vision measures p = o - b.
The offset's walk is kept out of o on purpose: then the encoder-rate part (o, v, a) is exactly the
steady-state design of `steady_state_design`, sharp enough for slip detection, and vision corrects
the pose through b. v and a are the wheels' story by construction, which is what slip detection
compares with the accelerometer; the pose estimate p = o - b is the one vision keeps honest.
Using o rather than p as a state also keeps P well conditioned: o is known to micrometres, p and b
to millimetres, and a (p, b) state would carry a correlation of -1 + 1e-7.
The axes decouple because the heading used to rotate the odometry increments is an input (the
filter's own heading estimate); heading errors and slip both land in b.

Vision delay: buffer and re-propagate. Every tick's posterior and its odometry measurement are kept
for `buffer_time`; a frame taken at t_taken updates the stored tick just before t_taken (measurement
predicted forward by the remaining fraction of a tick) and the filter is re-run to now, re-applying
other frames stored on the way. For this linear filter that is exactly the filter that had the frame
on time, for any latency, for dropped frames and for frames arriving out of order. State augmentation
would need a clone per frame in flight, taken at a camera instant the observer does not know (frames are
dropped), so it was not chosen. Cost: ~70 extra ticks per frame, measured in benchmarks/bench_observer.py.

Backends: "lean" (the default, per-tick path: compiled kernels on arrays, the upper triangle of P,
cosim.jit) and "filterpy" (the reference: the same tick and vision replay, one source, run as Python
with filterpy's KalmanFilter doing the predict and update steps on the full matrices). Tests check
that they agree.

Modules: params (parameters, vision sample, estimate), design (model matrices, the steady-state
design), core (the compiled state and step), reference (the filterpy backend), observer (the per-tick
observer), offline (run over logged arrays).
"""

from observers.kalman.design import (SteadyStateDesign, initial_covariance, process_noise,
                                     steady_state_design, transition)
from observers.kalman.observer import KalmanObserver
from observers.kalman.offline import ObserverRun, run_observer
from observers.kalman.params import AXES, Estimate, ObserverParams, VisionSample, frames_per_tick

__all__ = ["AXES", "Estimate", "KalmanObserver", "ObserverParams", "ObserverRun", "SteadyStateDesign",
           "VisionSample", "frames_per_tick", "initial_covariance", "process_noise", "run_observer",
           "steady_state_design", "transition"]
