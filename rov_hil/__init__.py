"""ROV hardware-in-the-loop bridge, 6-DOF model and model-gap diagnosis for AMC ROV-IV."""

__version__ = "0.1.0"
