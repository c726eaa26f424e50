"""What makes two uploads the same recording: a digest of the episodes parsed from them.

Two files of one recording differ in bytes (delimiter, quotes, line ends, column order and
names, ``1.50`` or ``1.5``) but not in what ingestion reads from them. The digest is over
that: for each episode in order, ``models.episode.Episode.content_hash`` (task, thresholds,
gains, angle and efforts as float64) and its ``time_s`` as little-endian float64. Not in it:
where the rows were in the file, the flags, warnings, optional channels (an annotated
export of a recording is still that recording). A patient has each recording once
(``sessions.import_session``, ADR 0018); migration 0009 computed it for the sessions
already stored, from their series.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable

import numpy as np

from models.episode import Episode

#: bumped if what the digest covers ever changes (the stored digests would then differ)
_VERSION = b"exotune recording 1\n"


class RecordingDigest:
    """The digest of a recording fed one episode at a time (a stored session's, read
    episode by episode)."""

    def __init__(self) -> None:
        self._h = hashlib.sha256(_VERSION)

    def add(self, e: Episode) -> None:
        self._h.update(e.content_hash().encode())
        self._h.update(np.ascontiguousarray(e.time_s, dtype="<f8").data.cast("B"))

    def hexdigest(self) -> str:
        return self._h.hexdigest()


def recording_sha256(episodes: Iterable[Episode]) -> str:
    """Hex SHA-256 of the recording the episodes are, in their order (see the module)."""
    d = RecordingDigest()
    for e in episodes:
        d.add(e)
    return d.hexdigest()
