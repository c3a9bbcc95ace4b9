"""The emulator's firmware reports AT_REST only while the arm is at rest (docs/bridge-protocol.md section 2:
ARM is refused unless the device is at rest). The flag used to stay set once it was: an arm reset to a raised
pose kept reporting AT_REST while it fell (pam3: at up to 4.7 rad/s), and an ARM was then accepted."""
from __future__ import annotations

import numpy as np

from backend.bridge import protocol as P
from backend.bridge.emulator import REST_HOLD_S, DeviceCore
from tests.bridge.tiny_device import make_motor, make_pam


def test_at_rest_clears_while_the_arm_moves_and_an_arm_is_then_refused():
    for make in (make_pam, make_motor):
        core = DeviceCore(make())
        assert core.on_reset(P.Reset((1.0, 1.2)), seq=1)
        st = core.tick()
        assert st.status & P.Status.AT_REST           # just placed: an ARM may come at once
        grace = round(REST_HOLD_S / core.dt)
        for _ in range(grace + 50):
            st = core.tick()
        assert np.abs(st.qdot).max() > 0.01                # it sinks under gravity, disarmed
        assert not st.status & P.Status.AT_REST, make.__name__
        assert not core.on_command(P.Command(P.Action.ARM, (0.0, 0.0)), seq=2)
        assert not core.armed and any(isinstance(m, P.Fault) and "not at rest" in m.detail for m in core.outbox)
