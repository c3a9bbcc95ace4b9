"""ExoRehab service: FastAPI app, database, session runtime, hardware bridge client, CLI."""
