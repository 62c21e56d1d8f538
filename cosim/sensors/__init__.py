"""Sensor models (design.md 5): encoders, vision, accelerometer. All randomness comes from the one
seeded numpy Generator of the run, passed in, so the same scenario and seed give the same log."""

from cosim.sensors.accelerometer import Accelerometer, AccelerometerParams
from cosim.sensors.encoders import Encoders, EncoderParams
from cosim.sensors.vision import Vision, VisionParams, VisionSample

__all__ = [
    "Accelerometer",
    "AccelerometerParams",
    "Encoders",
    "EncoderParams",
    "Vision",
    "VisionParams",
    "VisionSample",
]
