"""Errors the framework raises on purpose.

Every error a user can cause (a bad scene, an unknown plugin, an unstable kernel, a run that cannot
finish) is an :class:`EPError`; the command line prints its one-line message without a traceback.
"""


class EPError(Exception):
    """Base class of the framework's own errors."""


class SceneError(EPError):
    """A scene (config file) is invalid. The message names the dotted field, e.g.
    ``kernel.eshelby.kappa: Input should be greater than 0``."""


class PluginError(EPError):
    """Plugin discovery failed: unknown name, duplicate name, bad registration."""


class RunError(EPError):
    """A run cannot go on (unstable kernel, non-finite stress, an avalanche that never ends...)."""


class Interrupted(RunError):
    """SIGINT/SIGTERM stopped a run after writing a checkpoint. ``ep run`` exits with 128 + signal
    number (130 for SIGINT, 143 for SIGTERM)."""

    def __init__(self, signum: int, path: object, avalanches: int):
        import signal

        self.signum = int(signum)
        self.path = path
        self.avalanches = int(avalanches)
        name = signal.Signals(self.signum).name
        super().__init__(f"interrupted by {name} after avalanche {avalanches}: checkpoint written to {path}; "
                         f"continue with: ep run --resume {path}")

    def __reduce__(self):
        # rebuilt from its own arguments (the default would call __init__ with the message alone), so that
        # it crosses process boundaries (Dask workers, process pools) intact
        return (type(self), (self.signum, self.path, self.avalanches))


class AvalancheStopped(Exception):
    """A scheme gave a long avalanche up because the run is being stopped (a signal), with the state
    put back to where the avalanche began; the run checkpoints there (not a user-facing error).
    ``events``, ``active``: how far the avalanche had come."""

    def __init__(self, events: int, active: int):
        super().__init__(f"avalanche given up after {events} events ({active} sites active)")
        self.events, self.active = events, active
