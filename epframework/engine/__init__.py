"""The numerical engine shared by every lattice model: random streams usable inside compiled code,
stress propagation (real-space kernel columns and FFT convolution), initial stress fields, local
laws (:mod:`~epframework.engine.laws`), schemes (time-stepped, exact continuous-time, event-driven)
and the lattice rule base class (:mod:`~epframework.engine.lattice`), time-driven schemes
(:mod:`~epframework.engine.timed`).

Importing this package compiles (or loads from numba's cache) the engine; ``import epframework``
alone does not.
"""
from . import laws  # noqa: F401
from .lattice import EventDrivenRule, EventScheme, ExactScheme, LatticeRule, PicardScheme, Scheme, check_law  # noqa: F401
from .laws import Piece, switch_probability  # noqa: F401
from .propagator import Propagator, add_column, add_columns_scan, initial_stress, scan_unstable, stream_pass  # noqa: F401
from .rng import normal, uniform  # noqa: F401
from .timed import KineticMonteCarlo, TimedExact, TimedLoad, TimedPicard, TimedScheme  # noqa: F401
