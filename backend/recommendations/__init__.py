"""Recommendations: the objective, the evidence, the one assessment per task, the answer,
the applied settings.

``objective``  what "better" means for a patient's task, and its threshold bounds (stored)
``evidence``   the task's scored episodes, objective and bounds, read once per request
``assessment`` the one pure assessment of that evidence (per-pair scores, the pair, ...)
``answer``     the assessment in words: the recommendation the API, CLI, report show
``applied``    the pairs set on the device (stored): the recommendation's ``current``

Proposals (``backend.proposals``) and the outcomes answer read the same assessment.
"""
