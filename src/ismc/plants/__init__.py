"""The plants a closed loop can drive besides the analytic kernel: `mujoco_koala` (MuJoCo).

Import `ismc.plants.mujoco_koala` for it; it needs the ``mujoco`` extra (``pip install 'ismc[mujoco]'``).
This module itself is light (no MuJoCo, no numba): the command line's names of the MuJoCo plants
and the floor friction's accepted range, checked before anything is built.
"""
from __future__ import annotations

from ismc.errors import ParameterError, check_positive, fmt_value

#: ``--plant`` names of the MuJoCo robots -> their keys in `ismc.plants.mujoco_koala.ROBOTS`.
MUJOCO_PLANTS = {"mujoco": "koala", "mujoco-diffdrive": "diffdrive"}

#: [-] the tyre-floor friction a MuJoCo robot can be built at: ice-like to racing rubber.
MU_RANGE = (0.05, 2.0)


def check_mu(mu, name: str = "mu") -> float:
    """mu as a float in `MU_RANGE`, or a one-line ParameterError that states the range.

    >>> check_mu(0.2)
    0.2
    >>> check_mu(5)
    Traceback (most recent call last):
    ...
    ismc.errors.ParameterError: mu must be a tyre-floor friction coefficient in [0.05, 2], got 5
    """
    lo, hi = MU_RANGE
    try:
        x = check_positive(name, mu)
    except ParameterError:
        x = None
    if x is None or not lo <= x <= hi:
        shown = fmt_value(mu) if x is None else f"{x:g}"
        raise ParameterError(f"{name} must be a tyre-floor friction coefficient in [{lo:g}, {hi:g}], got {shown}")
    return x
