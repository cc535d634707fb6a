"""salamander-rt: fixed-rate control host for a salamander-inspired sprawling quadruped and its MuJoCo twin."""

__version__ = "0.1.0"
