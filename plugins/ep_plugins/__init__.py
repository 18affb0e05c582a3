"""The built-in plugins of epframework.

They register through the entry-point group ``epframework.plugins`` exactly as a third-party package
would, and import only the public API (:mod:`epframework.api`, and the compiled engine primitives of
:mod:`epframework.engine` inside the code paths that need them).
"""
from epframework import __version__  # noqa: F401  (the built-ins are part of the epframework distribution)
from epframework.api import hookimpl


@hookimpl
def ep_register_plugins():
    """Register the built-in plugins (the entry point of this package)."""
    from .drivers import Quasistatic
    from .kernels import CubicEshelby3D, Eshelby, QuenchedRandom, SymmetrizedEshelby3D
    from .observables import Avalanches, DistanceHistogram, Stress, XMin
    from .rules import Picard

    plugins = [Eshelby, SymmetrizedEshelby3D, CubicEshelby3D, QuenchedRandom, Picard, Quasistatic, XMin, DistanceHistogram, Avalanches, Stress]

    # random-walk and mean-field systems (paper sections II-III, docs/walkers.md)
    from .meanfield import LinWyart
    from .walkers import Extremal, FreeWalk, FreeWalkDriver, GaussianKicks, HeavyTailedKicks, PowerLawKicks, Reset

    plugins += [GaussianKicks, HeavyTailedKicks, PowerLawKicks, FreeWalk, Reset, LinWyart, FreeWalkDriver, Extremal]

    # mechanical noise on test sites (paper: effective mechanical noise; docs/mechanical_noise.md)
    from .noise import MechanicalNoise

    plugins += [MechanicalNoise]

    # event-driven instantaneous yielding (docs/physics.md, section 2, docs/event_driven.md)
    from .event_driven import EshelbyNormalized, EventDriven

    plugins += [EshelbyNormalized, EventDriven]

    # a lattice rule assembled in the scene from the engine's law pieces (docs/architecture.md)
    from .lattice_law import LatticeLaw

    plugins += [LatticeLaw]

    # finite strain rate, imposed stress, thermal activation (docs/rheology.md)
    from .rheology import Flow, ImposedStress, StrainRate, Thermal

    plugins += [StrainRate, ImposedStress, Thermal, Flow]

    # athermal quasistatic cyclic shear (two-sided yield; docs/physics.md, section 1)
    from .cyclic import Cyclic, CyclicObservable

    plugins += [Cyclic, CyclicObservable]

    # oscillatory shear and stress relaxation after a step strain (docs/rheology.md)
    from .oscillatory import Oscillatory, OscillatoryObservable, Relaxation, StepStrain

    plugins += [Oscillatory, OscillatoryObservable, StepStrain, Relaxation]
    return plugins
