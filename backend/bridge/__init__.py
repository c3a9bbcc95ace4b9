"""The hardware bridge: the exoskeleton device protocol over UDP, the bridge plant, the device emulator.

- `backend.bridge.protocol`: byte layouts, encode/decode, sequence filtering (docs/bridge-protocol.md).
- `backend.bridge.plant`: `BridgePlant`, the `sim.plant.Plant` protocol over the socket (server side).
- `backend.bridge.emulator`: a simulated device (the MuJoCo plant) behind the protocol (device side).
- `backend.bridge.factory`: `make_bridge_plant(address, device, ...)` for the session runtime.

Nothing here imports the web application (`backend.app`, `backend.api`) or the database.
"""


def contract_plant_factories() -> dict:
    """Factories of bridge plants for the Plant contract suite (see `backend.bridge.contract`)."""
    from backend.bridge.contract import contract_plant_factories as factories

    return factories()
