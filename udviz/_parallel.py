"""One lock for every launch of a parallel compiled kernel.

The kernels release the GIL, so without it two threads (a search and a design build, or
two dashboard sessions) could enter numba's parallel region at once, which some of its
threading layers (``workqueue``) do not allow.
"""

import threading

PARALLEL_LOCK = threading.Lock()
