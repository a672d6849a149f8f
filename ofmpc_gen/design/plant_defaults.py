"""Design settings chosen from the plant where neither the plant nor the user gives them:
the number of moves and the horizon (docs/plants.md, "Defaults taken from the plant").

Pure Python: :mod:`.options` uses it before any numerical library is loaded.
"""
from __future__ import annotations

import math

#: The decision variables a default design aims at (M x inputs): what a 4-10 kHz loop on a
#: Cortex-M4F solves with certified iterations.
DEFAULT_VARIABLES = 10


def default_moves(N: int, nu: int) -> int:
    """The default number of moves: about :data:`DEFAULT_VARIABLES` decision variables
    (round(10 / nu), at least 1, at most N)."""
    return max(1, min(int(N), int(round(DEFAULT_VARIABLES / max(1, int(nu))))))


#: The horizon of a stable plant when none is given (steps) ...
DEFAULT_HORIZON = 30
#: ... and, for an unstable one, the growth of its fastest unstable mode the steps after the
#: last move may see (inputs frozen: the QP's conditioning grows with its square).
TAIL_GROWTH = 10.0


def default_horizon(radius: float, M: int) -> int:
    """The default horizon: :data:`DEFAULT_HORIZON` for a stable plant (spectral radius
    ``radius`` <= 1 per period); for an unstable one the M moves plus the most steps in
    which its fastest unstable mode grows at most :data:`TAIL_GROWTH`-fold (at least one),
    at most DEFAULT_HORIZON (and at least M + 1): the tail the certificate's remedies
    accept (a refusal of the certificate names N only beyond it)."""
    if not radius > 1.0:
        return max(DEFAULT_HORIZON, int(M))
    tail = int(math.floor(math.log(TAIL_GROWTH) / math.log(radius) + 1e-12)) \
        if math.isfinite(radius) else 1
    return max(int(M) + 1, min(DEFAULT_HORIZON, int(M) + max(1, tail)))



__all__ = ["DEFAULT_HORIZON", "DEFAULT_VARIABLES", "TAIL_GROWTH", "default_horizon",
           "default_moves"]
