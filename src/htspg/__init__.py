"""htspg: heavy-tailed stochastic policy gradients for sparse-reward continuous control.

Importing the package registers its Gymnasium environments (``htspg/Mario1D-v0``,
``htspg/PathologicalMountainCar-v0``, ``htspg/SparsePendulum-v0``, ``htspg/SparseHopper-v0``;
the last through a lazy entry point, so MuJoCo is not imported until it is made).
"""

from htspg.envs import register_envs
from htspg.moved import install

register_envs()
install()  # the old import paths of the modules that moved, for one release

__version__ = "0.2.0"
