"""The numerical engine shared by every lattice model: random streams usable inside compiled code,
stress propagation (real-space kernel columns and FFT convolution), initial stress fields, local
laws (:mod:`~epframework.engine.laws`), the schemes (:mod:`~epframework.engine.scheme`: what they
share; :mod:`~epframework.engine.avalanche`: Euler, exact continuous-time, event-driven;
:mod:`~epframework.engine.timed`: time-driven), the table that picks one for a scene
(:mod:`~epframework.engine.resolve`) and the lattice rule base class (:mod:`~epframework.engine.lattice`).

Importing this package compiles (or loads from numba's cache) the engine; ``import epframework``
alone does not.
"""
# _cache first (before any engine module compiles): numba's cache of the engine keyed by all its sources
from . import _cache, laws, slots  # noqa: F401
from .avalanche import EulerScheme, EventScheme, ExactScheme, euler_credit  # noqa: F401
from .codegen import specialize  # noqa: F401
from .lattice import EventDrivenRule, LatticeRule  # noqa: F401
from .laws import Piece, switch_probability  # noqa: F401
from .local import LocalScheme  # noqa: F401
from .propagator import Propagator, add_column, add_columns_scan, initial_stress, scan_unstable, stream_pass  # noqa: F401
from .resolve import SCHEMES, SchemeChoice, SchemeRow, resolve_scheme  # noqa: F401
from .rng import normal, uniform  # noqa: F401
from .scheme import NEED_FFT, Scheme, check_law, compared_threshold, resolve_fft_threshold, run_with_fft  # noqa: F401
from .timed import ARRESTED, KineticMonteCarlo, Segment, TimedEuler, TimedExact, TimedLoad, TimedScheme, drive_segment  # noqa: F401
