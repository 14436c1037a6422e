"""The control plane: settings, database, ORM models, the job queue, job schemas and typed
results. Both the web app (`app`) and the worker (`worker`) import it; it imports neither."""
