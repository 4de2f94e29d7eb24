"""Taichi compute kernels: NumPy in, NumPy out, no I/O.

Importing this package allocates no field and does not start Taichi; call
``neuroplan.kernels.runtime.init`` first (the service and the tests do).
"""

import os

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")  # the machines here have no network
