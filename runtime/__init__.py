"""The robot process: the controller, its safety rules, the ROS 2 node and the control loop.

The contract, scan reduction, state builder and map grid moved to :mod:`tb3nav.core`; their
old import paths (``tb3nav.runtime.contract``, ``.scan``, ``.state``, ``.mapfile``) keep
working: they are the same module objects.
"""

import sys as _sys

from tb3nav.core import contract, mapfile, scan, state

for _m in (contract, mapfile, scan, state):
    _sys.modules[f"{__name__}.{_m.__name__.rsplit('.', 1)[1]}"] = _m
del _m
