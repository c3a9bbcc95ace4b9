"""ExoRehab control laws: pure numpy, no MuJoCo, no I/O, no clock.

Each law is a frozen, validated `Params`, a mutable `State`, and a pure
`step(params, state, inputs, dt) -> (state, output, telemetry)`.
"""
