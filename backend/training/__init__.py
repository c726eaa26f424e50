"""The job engine: durable job rows, a Celery task that runs them, the reaper, the model registry.

The job row in the database, not Celery, is the truth about a job (status,
progress, metrics, heartbeat, cancel request); Celery only carries "run job N",
which wakes a worker to claim the fairest queued job (round-robin by requester).
"""
