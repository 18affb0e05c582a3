"""The public API for plugin authors. Plugins import from here (and the compiled engine primitives
from :mod:`epframework.engine`, inside the code paths that need them) — nothing else of the core."""
from . import analysis  # noqa: F401
from .config import CoreConfig, LatticeConfig, NumericsConfig  # noqa: F401
from .errors import EPError, PluginError, RunError, SceneError  # noqa: F401
from .hookspecs import hookimpl  # noqa: F401
from .interfaces import (  # noqa: F401
    CONTROL_STRAIN_RATE,
    CONTROL_STRESS,
    CONTROL_TEMPERATURE,
    FLOW_ARREST,
    FLOW_CREEP,
    FLOW_RATE,
    FLOW_STRESS,
    FSS_HISTOGRAM,
    FSS_SIZES,
    FSS_STRESS,
    FSS_XMIN,
    ActivationRule,
    Curve,
    Driver,
    Event,
    FourierKernel,
    Kernel,
    Load,
    Observable,
    PlotSpec,
    Plugin,
    PluginConfig,
    kernel_kappa,
)
from .lattice import lattice_q2, pinned_sites, spread_sites  # noqa: F401
from .state import Context, State, Streams  # noqa: F401
