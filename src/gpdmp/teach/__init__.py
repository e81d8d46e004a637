"""Layer 3, teaching: the simulated teachers that demonstrate reaches (the HOAP-3's, any arm's).

The HOAP-3 teacher's names are re-exported here (``from gpdmp.teach import teach_paper_set``).
"""

from gpdmp.teach.hoap3 import *  # noqa: F403
from gpdmp.teach.hoap3 import __all__  # noqa: F401
