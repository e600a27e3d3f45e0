"""ddpg_trl: DDPG (Lillicrap et al., 2016) assembled from TorchRL components and wired by Hydra.

Importing the package picks a headless MuJoCo rendering backend (``MUJOCO_GL``) before dm_control or
TorchRL's envs import, since they read the variable once; see :mod:`ddpg_trl.rendering`. A value the
user set is kept.
"""

from ddpg_trl.rendering import select_gl_backend as _select_gl_backend

_select_gl_backend()

# tensordict loads triton (through torch.compile) on import; loading it after Mesa's GL libraries, which
# bring their own LLVM, crashes the process. Every part of ddpg_trl needs tensordict anyway.
import tensordict  # noqa: E402,F401

__version__ = "0.1.0"
