"""Independent Python reference (test oracle) for hitchdyn.

Never imports hitchdyn.  ``model`` holds the numpy implementations, ``symbolic`` the
sympy derivation (imported lazily by ``model.linearize``).
"""

from .model import *  # noqa: F401,F403
from .model import __all__ as _model_all

__all__ = list(_model_all)
