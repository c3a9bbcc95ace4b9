"""ExoRehab simulation: device models (MJCF), the Plant protocol and its MuJoCo implementation,
PAM actuation, the virtual patient, trajectories, the scenario runner.

Must not import from `backend` (the service depends on the simulation, never the reverse).
"""
