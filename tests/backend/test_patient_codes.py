"""Patient codes: one NFC spelling, and no two codes that look alike for one user (ADR 0016)."""

from __future__ import annotations

import unicodedata

import pytest

from backend import labels

LATIN = "P-A"
CYRILLIC = "\u0420-\u0410"  # Р-А
GREEK = "P-\u0391"  # P-Α
DECOMPOSED = "A\u0301-7"  # A + COMBINING ACUTE ACCENT
COMPOSED = "\u00c1-7"  # Á


def test_look_alike_codes_share_the_uts39_skeleton_and_others_do_not() -> None:
    assert len({LATIN, CYRILLIC, GREEK}) == 3
    assert labels.code_skeleton(LATIN) == labels.code_skeleton(CYRILLIC)
    assert labels.code_skeleton(LATIN) == labels.code_skeleton(GREEK)
    assert labels.code_skeleton("P-001") == labels.code_skeleton("P-OO1")  # digits and letters
    assert labels.code_skeleton(DECOMPOSED) == labels.code_skeleton(COMPOSED)
    assert labels.code_skeleton("P-001") != labels.code_skeleton("P-002")
    assert labels.code_skeleton("P-A") != labels.code_skeleton("p-a")  # UTS #39 keeps case
    assert labels.code_skeleton("患者-测试-001") != labels.code_skeleton("患者-测试-002")


def test_check_code_gives_nfc_and_bounds_the_normalised_length() -> None:
    assert labels.check_code(f"  {DECOMPOSED} ") == COMPOSED
    assert unicodedata.is_normalized("NFC", labels.check_code("e\u0301\u0327"))
    # U+2ADC FORKING is one character that NFC turns into two (a composition exclusion)
    with pytest.raises(ValueError, match="at most 64 characters; this one 66"):
        labels.check_code("\u2adc" * 33)


def test_the_api_stores_codes_in_nfc_and_finds_them_by_either_spelling(client) -> None:
    r = client.post("/api/v1/patients", json={"code": DECOMPOSED})
    assert r.status_code == 201, r.text
    assert r.json()["code"] == COMPOSED
    r = client.post("/api/v1/patients", json={"code": COMPOSED})
    assert r.status_code == 409
    (err,) = r.json()["errors"]
    assert (err["code"], err["column"]) == ("conflict", "code")
    listing = client.get("/api/v1/patients", params={"q": "A\u0301"}).json()
    assert [p["code"] for p in listing["items"]] == [COMPOSED]


@pytest.mark.parametrize(
    ("look_alike", "difference"),
    [
        (CYRILLIC, "character 1 is U+0420 CYRILLIC CAPITAL LETTER ER, not U+0050 LATIN CAPITAL"),
        (GREEK, "character 3 is U+0391 GREEK CAPITAL LETTER ALPHA, not U+0041 LATIN CAPITAL"),
    ],
)
def test_a_look_alike_of_a_code_the_caller_sees_is_refused_naming_it(
    client, look_alike, difference
) -> None:
    first = client.post("/api/v1/patients", json={"code": LATIN}).json()
    r = client.post("/api/v1/patients", json={"code": look_alike})
    assert r.status_code == 409, r.text
    (err,) = r.json()["errors"]
    assert (err["code"], err["column"]) == ("confusable", "code")
    assert f"looks like the code {LATIN!r} of patient {first['id']}" in err["message"]
    assert difference in err["message"]
    assert [p["code"] for p in client.get("/api/v1/patients").json()["items"]] == [LATIN]


def test_renaming_to_a_look_alike_of_another_patient_is_refused_but_of_its_own_is_not(client):
    a = client.post("/api/v1/patients", json={"code": "P-001"}).json()
    b = client.post("/api/v1/patients", json={"code": "Q-001"}).json()
    r = client.patch(f"/api/v1/patients/{b['id']}", json={"code": "P-OO1"})
    assert r.status_code == 409, r.text
    assert "'P-001'" in r.json()["errors"][0]["message"]
    assert client.get(f"/api/v1/patients/{b['id']}").json()["code"] == "Q-001"
    # the patient's own code in other letters: nobody else looks like it
    r = client.patch(f"/api/v1/patients/{a['id']}", json={"code": "P-OO1"})
    assert r.status_code == 200, r.text
    assert r.json()["code"] == "P-OO1"


def test_a_look_alike_only_invisible_patients_have_is_free(client, client_as) -> None:
    """The uniqueness scope of ADR 0004: refusing would tell the clinician it exists."""
    client.post("/api/v1/patients", json={"code": LATIN})
    c = client_as("clinician")
    r = c.post("/api/v1/patients", json={"code": CYRILLIC})
    assert r.status_code == 201, r.text
    # the admin sees both and can rename neither into the other's look-alike
    r = client.post("/api/v1/patients", json={"code": GREEK})
    assert r.status_code == 409 and r.json()["errors"][0]["code"] == "confusable"


def test_the_service_normalises_whoever_calls_and_the_row_keeps_its_skeleton(database) -> None:
    from sqlalchemy import select

    from backend import patients
    from backend.db import PatientRow
    from backend.errors import Conflict, domain_status

    with database.session() as s:
        p = patients.create_patient(DECOMPOSED, db=s)
        assert (p.code, p.code_skeleton) == (COMPOSED, labels.code_skeleton(COMPOSED))
        with pytest.raises(Conflict) as exc:
            patients.create_patient("\u00c1-7", db=s)  # the same code, composed
        assert domain_status(exc.value) == 409
        assert patients.get_patient_by_code(DECOMPOSED, db=s) is p
    with database.session() as s:
        (row,) = s.scalars(select(PatientRow)).all()
        row.code = CYRILLIC  # any assignment keeps the skeleton in step
        assert row.code_skeleton == labels.code_skeleton(LATIN)


def test_cli_import_normalises_and_refuses_a_look_alike_storing_nothing(
    cli_env, tmp_path, capsys
) -> None:
    from backend.cli import main
    from backend.db import Database
    from backend.ingest.writers import to_canonical_csv
    from models.simulator import simulate_episodes
    from tests.conftest import table_counts

    eps = simulate_episodes(["reach"], [(20, 30)], episodes_per_pair=1, duration_s=4.0, seed=3)
    f = tmp_path / "s.csv"
    f.write_bytes(to_canonical_csv(eps))
    assert main(["import", DECOMPOSED, str(f), "--task", "reach"]) == 0
    assert f"for {COMPOSED}:" in capsys.readouterr().out
    db = Database(cli_env.database_url)
    try:
        before = table_counts(db)
        assert before["patient"] == 1 and before["session"] == 1
        assert main(["import", "\u0410\u0301-7", str(f), "--task", "reach"]) == 1  # Cyrillic А́
        err = capsys.readouterr().err
        assert f"looks like the code {COMPOSED!r}" in err, err
        assert table_counts(db) == before
    finally:
        db.dispose()


def test_the_migration_keeps_look_alike_rows_and_gives_each_code_nfc_and_its_skeleton(tmp_path):
    """An old database may hold look-alike codes, even one code in two spellings: the
    upgrade keeps every row (no unique index to fail on) and the service refuses new ones."""
    import datetime as dt

    import sqlalchemy as sa

    from backend import migrate
    from backend.db import Database

    url = f"sqlite:///{tmp_path / 'old.db'}"
    migrate.upgrade(url, "0008")
    old = [LATIN, CYRILLIC, DECOMPOSED, COMPOSED]
    now = dt.datetime(2026, 1, 1, tzinfo=dt.UTC)
    patient = sa.table("patient", sa.column("id"), sa.column("code"), sa.column("created_at"),
                       sa.column("updated_at"))  # fmt: skip
    db = Database(url)
    with db.engine.begin() as conn:
        conn.execute(
            patient.insert(),
            [
                {"id": i, "code": c, "created_at": now, "updated_at": now}
                for i, c in enumerate(old, 1)
            ],
        )
    migrate.upgrade(url)
    with db.engine.connect() as conn:
        rows = conn.execute(
            sa.text("SELECT id, code, code_skeleton FROM patient ORDER BY id")
        ).all()
    assert [(r.id, r.code) for r in rows] == [
        (1, LATIN),
        (2, CYRILLIC),
        (3, COMPOSED),
        (4, COMPOSED),
    ]
    assert [r.code_skeleton for r in rows] == [labels.code_skeleton(c) for c in old]
    assert rows[0].code_skeleton == rows[1].code_skeleton
    db.dispose()
    migrate.downgrade(url, "0008")
    db = Database(url)
    with db.engine.connect() as conn:
        assert conn.execute(sa.text("SELECT count(*) FROM patient")).scalar() == 4
    db.dispose()


def test_the_openapi_schema_states_the_rules(client) -> None:
    spec = client.get("/api/v1/openapi.json").json()
    for path, method in (("/api/v1/patients", "post"), ("/api/v1/patients/{patient_id}", "patch")):
        described = spec["paths"][path][method]["responses"]["409"]["description"]
        assert "`confusable`" in described and "UTS #39" in described
    code = spec["components"]["schemas"]["PatientCreate"]["properties"]["code"]
    assert "NFC" in code["description"] and code["maxLength"] == 64
