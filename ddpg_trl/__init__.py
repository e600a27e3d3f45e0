"""ddpg_trl: DDPG (Lillicrap et al., 2016) assembled from TorchRL components and wired by Hydra.

Importing the package picks a headless MuJoCo rendering backend (EGL) unless ``MUJOCO_GL`` is set
already: dm_control reads the variable once, at import time.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"
