"""epframework: elastoplastic models of amorphous solids from interchangeable plugins.

``import epframework`` is light: it loads no compiled code. See :mod:`epframework.api` for the
plugin interfaces and :class:`epframework.simulation.Simulation` for the run loop.
"""
__version__ = "0.1.0"
