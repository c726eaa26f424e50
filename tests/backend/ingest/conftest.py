from pathlib import Path

import pytest

from backend.ingest import IngestError, UploadMeta, ingest

HERE = Path(__file__).parent
SAMPLES = HERE / "samples"
CORPUS = HERE / "corpus"


def parse(data: bytes | str, **meta):
    if isinstance(data, str):
        data = data.encode("utf-8")
    meta.setdefault("task", "vertical")
    return ingest(data, UploadMeta(**meta))


def problems(data: bytes | str, **meta):
    with pytest.raises(IngestError) as ei:
        parse(data, **meta)
    assert ei.value.status == 422
    return ei.value.problems


def codes(data, **meta):
    return [p.code for p in problems(data, **meta)]
