"""Layer 4, the reaching controller: the 120 Hz loop that finds, follows, grasps and returns.

Its names are re-exported here (``from gpdmp.reach import ReachController``).
"""

from gpdmp.reach.controller import *  # noqa: F403
from gpdmp.reach.controller import __all__  # noqa: F401
