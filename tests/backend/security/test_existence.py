"""No existence oracle: what a clinician cannot see, it cannot learn exists (ADR 0004)."""

from __future__ import annotations

from backend.db import ModelRow


def _model_of(database, patient_id: int) -> int:  # noqa: ANN001
    """A model row of ``patient_id`` (its content does not matter to these checks)."""
    with database.session() as s:
        m = ModelRow(
            patient_id=patient_id,
            scope="vertical",
            task="vertical",
            tasks=["vertical"],
            config={},
            reward={},
            dataset={},
            metrics={},
            evaluation={},
            recommendation={},
            artifact=b"x",
            artifact_sha256="0" * 64,
        )
        s.add(m)
        s.flush()
        return m.id


def test_a_code_taken_by_an_invisible_patient_answers_like_a_free_one(client, client_as):
    hidden = client.post("/api/v1/patients", json={"code": "HIDDEN-1"}).json()
    c = client_as("clinician")
    # create: the same answer as for a code nobody has
    free = c.post("/api/v1/patients", json={"code": "FREE-1"})
    taken = c.post("/api/v1/patients", json={"code": "HIDDEN-1"})
    assert (free.status_code, taken.status_code) == (201, 201), taken.text
    assert taken.json()["id"] != hidden["id"]
    assert "already exists" not in taken.text
    # rename: the same
    mine = c.post("/api/v1/patients", json={"code": "MINE-2"}).json()
    r = c.patch(f"/api/v1/patients/{mine['id']}", json={"code": "HIDDEN-1-B"})
    assert r.status_code == 200
    client.post("/api/v1/patients", json={"code": "HIDDEN-2"})
    r = c.patch(f"/api/v1/patients/{mine['id']}", json={"code": "HIDDEN-2"})
    assert r.status_code == 200, r.text
    # the hidden patients are untouched, and still invisible
    assert client.get(f"/api/v1/patients/{hidden['id']}").json()["code"] == "HIDDEN-1"
    assert c.get(f"/api/v1/patients/{hidden['id']}").status_code == 404


def test_a_code_the_caller_can_see_is_still_a_conflict(client, client_as):
    c = client_as("clinician")
    mine = c.post("/api/v1/patients", json={"code": "SEEN-1"}).json()
    r = c.post("/api/v1/patients", json={"code": "SEEN-1"})
    assert r.status_code == 409 and "SEEN-1" in r.text
    other = c.post("/api/v1/patients", json={"code": "SEEN-2"}).json()
    assert c.patch(f"/api/v1/patients/{other['id']}", json={"code": "SEEN-1"}).status_code == 409
    # the admin sees every patient: any taken code is a conflict for it
    assert client.post("/api/v1/patients", json={"code": "SEEN-1"}).status_code == 409
    assert mine["code"] == "SEEN-1"


def test_granting_a_second_patient_with_the_same_code_is_refused(client, client_as):
    c = client_as("clinician")
    admins = client.post("/api/v1/patients", json={"code": "TWIN"}).json()
    assert c.post("/api/v1/patients", json={"code": "TWIN"}).status_code == 201
    r = client.post(f"/api/v1/patients/{admins['id']}/access/{c.user_id}")
    assert r.status_code == 409 and "TWIN" in r.text


def test_another_patients_model_id_answers_like_a_missing_one(client, client_as, database):
    c = client_as("clinician")
    mine = c.post("/api/v1/patients", json={"code": "MODEL-MINE"}).json()
    other = client.post("/api/v1/patients", json={"code": "MODEL-OTHER"}).json()
    foreign = _model_of(database, other["id"])
    body = {"task": "vertical", "biceps_threshold": 20, "triceps_threshold": 25}
    answers = [
        c.post(
            f"/api/v1/patients/{mine['id']}/applied",
            json={**body, "source": "recommendation", "model_id": mid},
        )
        for mid in (foreign, 999_999)
    ]
    assert [a.status_code for a in answers] == [422, 422]
    msgs = [a.json()["errors"][0]["message"] for a in answers]
    assert msgs[0].replace(str(foreign), "N") == msgs[1].replace("999999", "N")
    # the admin, who may see the other patient, gets the same answer too
    r = client.post(
        f"/api/v1/patients/{mine['id']}/applied",
        json={**body, "source": "recommendation", "model_id": foreign},
    )
    assert r.status_code == 422
