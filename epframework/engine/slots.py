"""The named slots of the small counter arrays that the compiled loops of the Euler, event-driven and kinetic
Monte Carlo schemes read and write (``ints``: int64, ``acc``: float64), as the exact scheme names its own
(``I_*``/``F_*`` in :mod:`epframework.engine.exact`).

Module-level integers are compile-time constants for numba, so a named slot costs what a number did; the
generated modules import them, and their content hash covers this file (:mod:`epframework.engine.codegen`),
so a changed slot recompiles every loop that uses it.
"""

# --- Euler scheme: avalanche(..., ints, acc) and drive(..., ints, acc) -------------------------------------
E_ACTIVE = 0  # sites active (the first ones of ``alist``)
E_TOUCHED = 1  # sites touched (listed in ``touched``, flagged in ``tflag``)
E_STEPS = 2  # steps of the current avalanche call
E_CAND = 3  # sites listed in ``cand`` (above their threshold)
E_COLUMNS = 4  # kernel columns added in real space
E_FFT_STEPS = 5  # steps propagated by FFT (handed to the caller)
E_DONE = 6  # drive: steps done in this segment
E_CALL_STEPS = 7  # drive: the step limit of the current avalanche call
E_QUOTA = 8  # drive: avalanche calls (steps not skipped) left before it pauses (counted down)
E_AVALANCHE_INTS = 6  # length of ``ints`` for the avalanche loop (slots up to E_FFT_STEPS)
E_INTS = 9  # length of ``ints`` for drive
E_SIZE = 0  # acc: plastic strain of the avalanche (or of the segment)
E_LOADED = 1  # acc, drive only: strain loaded in the segment
E_AVALANCHE_ACC = 1  # length of ``acc`` for the avalanche loop
E_ACC = 2  # length of ``acc`` for drive

# --- event-driven scheme: avalanche(..., ints, acc) --------------------------------------------------------
V_FAILURES = 0  # failures
V_TOUCHED = 1  # sites touched
V_STEPS = 2  # failures (random, extremal orders) or sweeps (synchronous)
V_INTS = 3
V_SIZE = 0  # acc: Σ dσ
V_ACC = 1

# --- kinetic Monte Carlo (thermal activation under imposed stress): segment(..., ints, acc) ----------------
K_FAILURES = 0
K_TOUCHED = 1
K_INTS = 2
K_CLOCK = 0  # acc: the clock
K_SIZE = 1  # acc: Σ dσ
K_ACC = 2
