"""One session core for every driver: the offline runner, the live runtime, the benchmarks (`sim.session.core`).

    core.py       SessionCore: plant + mode + safety supervisor + game + the sample row, clock-free
    parts.py      Factories (where each part comes from), SpecError (the part a spec got wrong)
    reference.py  SessionReference: the trajectory on the session's reference clock, approaches to it
    placement.py  placing a simulated arm before its run: what holds it there (motor torque, filled muscles)
    game.py       the touch-the-ball game of seed 001 section 3
    states.py     the session states and end reasons

It lives in sim/ because the offline runner does, and sim/ must not import backend/: the service's live runtime
(`backend.runtime`) drives it and adds pacing, IPC and storage only.
"""

from sim.session.core import CHUNK_MAX_SAMPLES, HAND_FORCE_MAX_N, CommandError, SessionCore
from sim.session.parts import Factories, SpecError

__all__ = ["CHUNK_MAX_SAMPLES", "HAND_FORCE_MAX_N", "CommandError", "Factories", "SessionCore", "SpecError"]
