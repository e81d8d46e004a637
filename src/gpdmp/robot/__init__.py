"""Layer 3, robots: the kinematics protocol, the HOAP-3, any URDF/MJCF arm, IK and the safety guard.

The robot protocols and the HOAP-3's names are re-exported here
(``from gpdmp.robot import HOAP3, Robot``); :mod:`gpdmp.robot.hoap3` lists them.
"""

from gpdmp.robot.hoap3 import *  # noqa: F403
from gpdmp.robot.hoap3 import __all__  # noqa: F401
