"""The compile-time switches of a kernel, with the defaults the template modules run with.

The template modules of `ismc.simulation.kernel` (plant, sensors, controller, loop) import these
names in their specialization block; `ismc.simulation.kernel.specialize` writes a module per
kernel key in which they are constants (and the law's functions are those of the key's law),
so numba removes the code of every switched-off layer.
"""
from ismc.control.laws.pid import commit as law_commit  # noqa: F401
from ismc.control.laws.pid import init as law_init  # noqa: F401
from ismc.control.laws.pid import update as law_update  # noqa: F401

CMD_TORQUE, CMD_SPEED, CMD_VELOCITY = 0, 1, 2
COMMAND = CMD_TORQUE
REF_KIND = 0
HAS_LAG = True
HAS_ENVELOPE = True
HAS_FRICTION = True
DIST_KIND = 1
ENCODERS = True
NOISY = True
DELAY = True
LATENCY = True
SPEED_MODE = 0
HAS_TRACTION = True
