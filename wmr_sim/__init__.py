"""wmr-sim: multibody (MuJoCo) testbed for wheel-position control of a two-wheeled mobile robot.

Reproduces and extends Huynh, Verlinden, Vande Wouwer (2017), "Comparative
Application of Model Predictive Control Strategies to a Wheeled Mobile
Robot", J. Intell. Robot. Syst. Only this package talks to MuJoCo and rerun.
"""
from .errors import ConfigError, InputError, ModelError, SimulationDiverged, WmrSimError

__version__ = "0.1.0"

__all__ = ["WmrSimError", "ModelError", "ConfigError", "InputError", "SimulationDiverged", "__version__"]
