"""Sessions: what was recorded, stored and read back.

``service``  the use cases: the upload (``import_session``, ``store_session``), deleting a session
``queries``  the reads: sessions, the export (canonical CSV), episodes and their arrays, a
             patient's tasks (``resolve_task``), ``load_episodes``, ``episode_keys``
"""

from backend.sessions.queries import (
    EpisodeKey,
    episode_arrays,
    episode_key,
    episode_keys,
    export_csv,
    get_all_sessions,
    get_episode,
    get_session,
    load_episodes,
    patient_tasks,
    raw_file,
    resolve_task,
    resolve_tasks,
    session_answer,
    upload_times,
)
from backend.sessions.service import delete_session, find_duplicate, import_session, store_session

__all__ = [
    "EpisodeKey",
    "delete_session",
    "episode_arrays",
    "episode_key",
    "episode_keys",
    "export_csv",
    "find_duplicate",
    "get_all_sessions",
    "get_episode",
    "get_session",
    "import_session",
    "load_episodes",
    "patient_tasks",
    "raw_file",
    "resolve_task",
    "resolve_tasks",
    "session_answer",
    "upload_times",
    "store_session",
]
