"""Top-drive controllers: discrete-time, physical gains, tuning rules from the plant."""

from controllers.base import Controller
from controllers.open_loop import OpenLoop

__all__ = ["Controller", "OpenLoop", "CONTROLLERS"]

#: Controller names known to the command line, with a one-line description.
CONTROLLERS = {
    "open-loop": "the paper's drive: constant armature voltage V = K_m·n·ω_D (dc-motor), "
    "ω_D (speed source) or the scenario torque (torque source)",
}
