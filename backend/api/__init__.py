"""HTTP layer: dependencies, schemas and routes under ``/api``."""
