"""Switch: learning agile skill switching for humanoid robots (Unitree G1, MuJoCo)."""

__version__ = "0.1.0"
