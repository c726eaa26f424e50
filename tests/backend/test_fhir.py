"""The FHIR export: a collection Bundle valid against FHIR R4B, with no direct identifiers."""

from __future__ import annotations

import json

import pytest

from tests.backend.report_fixtures import (
    APPLIED_NOTES,
    FILE_NAME,
    GRID,
    PATIENT_NOTES,
    SESSION_NOTES,
    World,
    world_fixture,
)

world = pytest.fixture(scope="module")(world_fixture)
PARAM = "urn:exotune:fhir:myopro-parameter"


def validate(bundle: dict) -> None:
    """The bundle and every entry's resource against the R4B models (not the default R5 ones)."""
    from fhir.resources.R4B import get_fhir_model_class
    from fhir.resources.R4B.bundle import Bundle

    Bundle.model_validate(bundle)
    for entry in bundle["entry"]:
        res = entry["resource"]
        get_fhir_model_class(res["resourceType"]).model_validate(res)


def by_type(bundle: dict, kind: str) -> list[dict]:
    return [e["resource"] for e in bundle["entry"] if e["resource"]["resourceType"] == kind]


def params(request: dict) -> dict[str, object]:
    out = {}
    for p in request["parameter"]:
        code = p["code"]["coding"][0]
        assert code["system"] == PARAM
        value = p.get("valueQuantity", {}).get(
            "value", p.get("valueCodeableConcept", {}).get("text")
        )
        out[code["code"]] = value
    return out


@pytest.fixture(scope="module")
def exported(world: World) -> dict:
    r = world.client.get(f"/api/v1/patients/{world.trained.patient_id}/fhir")
    assert r.status_code == 200, r.text
    assert r.headers["content-type"].startswith("application/fhir+json")
    return r.json()


def test_bundle_validates_against_r4b(exported: dict) -> None:
    assert exported["resourceType"] == "Bundle" and exported["type"] == "collection"
    validate(exported)
    kinds = sorted({e["resource"]["resourceType"] for e in exported["entry"]})
    assert kinds == [
        "Device",
        "DeviceRequest",
        "Observation",
        "Patient",
        "Practitioner",
        "Provenance",
    ]
    urls = [e["fullUrl"] for e in exported["entry"]]
    assert len(set(urls)) == len(urls) and all(u.startswith("urn:uuid:") for u in urls)
    # Every reference points at an entry of the bundle.
    text = json.dumps(exported)
    for ref in set(__import__("re").findall(r'"reference": "([^"]+)"', text)):
        assert ref in urls, ref


def test_the_validation_is_r4b_and_can_fail(exported: dict) -> None:
    """R4B refuses a request without ``intent``; R5 (the package's default) refuses ours."""
    from fhir.resources.devicerequest import DeviceRequest as R5DeviceRequest
    from pydantic import ValidationError

    bad = json.loads(json.dumps(exported))
    req = by_type(bad, "DeviceRequest")[0]
    with pytest.raises(ValidationError):
        R5DeviceRequest.model_validate(req)  # R5 renamed codeReference to code
    del req["intent"]
    with pytest.raises(ValidationError):
        validate(bad)


def test_the_resources_say_what_was_recommended_from_what(world: World, exported: dict) -> None:
    t = world.trained
    (patient,) = by_type(exported, "Patient")
    assert set(patient) == {"resourceType", "identifier"}
    assert patient["identifier"] == [{"system": "urn:exotune:patient-code", "value": t.code}]
    devices = {d["deviceName"][0]["name"]: d for d in by_type(exported, "Device")}
    assert set(devices) == {
        "MyoPro 2",
        "exotune recommender",
        f"exotune model {t.model_id} (vertical)",
    }
    myopro, recommender = devices["MyoPro 2"], devices["exotune recommender"]
    model = devices[f"exotune model {t.model_id} (vertical)"]
    assert myopro["deviceName"][0]["name"] == "MyoPro 2"
    assert myopro["property"][0]["valueCode"][0]["text"] == "left"
    assert recommender["deviceName"][0]["name"] == "exotune recommender"
    assert {"system": "urn:exotune:model-id", "value": str(t.model_id)} in model["identifier"]
    # a request per task with a recommendation, a model or not (horizontal has none)
    requests = {params(r)["task"]: r for r in by_type(exported, "DeviceRequest")}
    assert set(requests) == {"vertical", "horizontal"}
    request = requests["vertical"]
    assert request["intent"] == "proposal"
    rec = t.recommendation
    assert params(request) == {
        "biceps-threshold": rec["biceps_threshold"],
        "triceps-threshold": rec["triceps_threshold"],
        "task": "vertical",
        "confidence": rec["confidence"],
        "expected-score": rec["score"]["mean"],
        "expected-score-range": None,
        "confirmation": rec["confirmation"]["message"],
    }
    (rng,) = [p["valueRange"] for p in request["parameter"] if "valueRange" in p]
    assert rng["low"]["value"] == rec["score"]["ci_low"]
    assert rng["high"]["value"] == rec["score"]["ci_high"]
    observations = by_type(exported, "Observation")
    assert len(observations) == 2 * len(GRID)  # one per recorded pair of each task
    summary = world.client.get(f"/api/v1/patients/{t.patient_id}/summary?task=vertical").json()
    first = summary["pairs"][0]
    obs = next(
        o
        for o in observations
        if [c.get("valueString") for c in o["component"] if c.get("valueString")] == ["vertical"]
        and o["component"][0]["valueQuantity"]["value"] == first["biceps_threshold"]
        and o["component"][1]["valueQuantity"]["value"] == first["triceps_threshold"]
    )
    values = {c["code"]["coding"][0]["code"]: c for c in obs["component"]}
    assert values["biceps_mean"]["valueQuantity"]["value"] == pytest.approx(first["biceps_mean"])
    assert values["episodes"]["valueInteger"] == first["episodes"]
    (prov,) = by_type(exported, "Provenance")
    assert prov["agent"][0]["who"]["display"] == f"exotune model {t.model_id}"
    with world.database.session() as s:
        from backend.db import ModelRow

        sha = s.get(ModelRow, t.model_id).dataset["sha256"]
    assert prov["entity"][0]["what"]["identifier"]["value"] == sha


def test_no_direct_identifiers(exported: dict) -> None:
    text = json.dumps(exported)
    for secret in (FILE_NAME, "jane", "Jane", PATIENT_NOTES, SESSION_NOTES, APPLIED_NOTES, "Doe"):
        assert secret not in text
    (patient,) = by_type(exported, "Patient")
    for field in ("name", "birthDate", "gender", "address", "telecom"):
        assert field not in patient


def test_traces_on_request_as_sampled_data(world: World) -> None:
    r = world.client.get(f"/api/v1/patients/{world.trained.patient_id}/fhir?traces=true")
    assert r.status_code == 200, r.text
    bundle = r.json()
    validate(bundle)
    traces = [o for o in by_type(bundle, "Observation") if "valueSampledData" in o]
    assert len(traces) == 2 * len(GRID)
    sd = traces[0]["valueSampledData"]
    assert sd["dimensions"] == 1 and sd["period"] == pytest.approx(50.0, rel=0.05)  # 20 Hz
    samples = sd["data"].split()
    assert len(samples) > 100 and all(s == "E" or float(s) == float(s) for s in samples)
    assert traces[0]["component"][-1]["code"]["coding"][0]["code"] == "elbow-angle-trace.ci_high"


def test_unknown_patient_is_404(world: World) -> None:
    assert world.client.get("/api/v1/patients/999999/fhir").status_code == 404


def test_a_patient_without_sessions_exports_a_valid_bundle(world: World) -> None:
    c = world.client
    pid = c.post("/api/v1/patients", json={"code": "P-EMPTY", "notes": "Jane Roe"}).json()["id"]
    r = c.get(f"/api/v1/patients/{pid}/fhir?traces=true")
    assert r.status_code == 200, r.text
    bundle = r.json()
    validate(bundle)
    assert sorted(e["resource"]["resourceType"] for e in bundle["entry"]) == ["Device", "Patient"]
    assert "Jane" not in r.text
