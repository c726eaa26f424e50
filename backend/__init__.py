"""exotune: offline multi-agent RL threshold recommendations for MyoPro 2 fitting."""

__version__ = "0.1.0"
