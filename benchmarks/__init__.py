"""Reproductions of the seeds' experiments and speed measurements (run by `exo bench`)."""
