"""Where the data that ships inside the package lives (``src/otil/shipped``).

The quickstart's demos (cartpole_swingup, states and frames) ship with every install, so that
``pip install otil`` can run ``otil quickstart``; the other tasks' demos and the experts are in a clone's
``data/`` (``make demos`` remakes them), and an install without it says so when a task needs them.
"""

from __future__ import annotations

import os

#: the package's own data directory
SHIPPED_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "shipped")
#: the quickstart's demos (data/demos/cartpole_swingup.npz in a clone links here)
SHIPPED_DEMOS = os.path.join(SHIPPED_DIR, "cartpole_swingup.npz")
