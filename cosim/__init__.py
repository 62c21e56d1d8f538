"""turtle-cosim: FMI co-simulation of the TU/e Turtle omniwheel robot and its traction control."""

__version__ = "0.1.0"
