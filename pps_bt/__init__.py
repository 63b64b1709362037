"""pps-bt: safe human-robot handovers on a simulated iCub.

Behaviour trees (py_trees) over an Object Properties Collector, a peripersonal-space
reactive controller on mink, and a multiple-Cartesian-point planner on OMPL, running on
a dm_control/MuJoCo iCub. All positions are in metres in the robot root frame unless a
name says otherwise; angles in radians; times in seconds of simulated time.
"""

from pps_bt.errors import ConfigurationError, ModelError, PPSBTError

__version__ = "0.1.0"
__all__ = ["ConfigurationError", "ModelError", "PPSBTError", "__version__"]
