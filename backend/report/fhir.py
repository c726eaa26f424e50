"""The patient's record as a FHIR R4B ``Bundle`` of type ``collection`` (plain JSON).

Resources: the ``Patient`` (its only identifier the pseudonymous code), the
``Device`` (MyoPro 2, with the side and its ``serialNumber`` when the patient's device
has them), a software ``Device`` per model and one for exotune's recommender, the
signed-in clinician who exported it as a ``Practitioner`` (named as the account is,
the ``performer`` of each request: who sets the thresholds), a ``DeviceRequest`` per
task for the recommended thresholds whenever there is a recommendation (with its
expected score, 95% interval, confidence and confirmation, read from the task's one
assessment as the card does), an
``Observation`` per recorded pair with its metrics as components (and, on request,
one per pair with the mean angle trace as ``valueSampledData``), and a
``Provenance`` per model naming it and its dataset fingerprint. Nothing typed about
the patient (notes, file names) is exported; the device's serial number is. Codes of
our own are in the systems below (README, "FHIR export"). The tests validate the
bundle with ``fhir.resources.R4B``.
"""

from __future__ import annotations

import datetime as dt
import math
import uuid
from typing import Any

import numpy as np

from backend.recommendations.answer import CONFIDENCE_DEFINITION
from backend.report.collect import (
    MetricInfo,
    ModelInfo,
    PairEvidence,
    PreferenceLine,
    Report,
    TaskReport,
    Trace,
)

PATIENT_SYSTEM = "urn:exotune:patient-code"
PARAMETER_SYSTEM = "urn:exotune:fhir:myopro-parameter"
METRIC_SYSTEM = "urn:exotune:fhir:pair-metric"
MODEL_SYSTEM = "urn:exotune:model-id"
USER_SYSTEM = "urn:exotune:user-name"
CONFIRMATION_SYSTEM = "urn:exotune:fhir:confirmation"
ARTIFACT_SYSTEM = "urn:exotune:model-artifact-sha256"
DATASET_SYSTEM = "urn:exotune:dataset-sha256"
UCUM = "http://unitsofmeasure.org"
SNOMED = "http://snomed.info/sct"
OBSERVATION_CATEGORY = "http://terminology.hl7.org/CodeSystem/observation-category"
PARTICIPANT_TYPE = "http://terminology.hl7.org/CodeSystem/provenance-participant-type"
SIDES = {"right": ("24028007", "Right"), "left": ("7771000", "Left")}
#: Parameter codes of the MyoPro settings (DeviceRequest.parameter, Observation.component).
PARAMETERS = {
    "biceps-threshold": "Biceps EMG threshold (device effort scale 0-100)",
    "triceps-threshold": "Triceps EMG threshold (device effort scale 0-100)",
    "task": "Task the setting is for",
    "confidence": CONFIDENCE_DEFINITION,
    "expected-score": "Expected score of holding the pair for a session (higher is better)",
    "expected-score-range": "95% interval of the expected score",
    "confirmation": "Whether the pair can be set as it is, or must be recorded first",
}
_NS = uuid.UUID("5d3f0a4e-8a8f-4c55-9d1e-6f1f3c2b7a10")


def _ref(full_url: str) -> dict[str, str]:
    return {"reference": full_url}


def _when(t: dt.datetime | dt.date) -> str:
    if isinstance(t, dt.datetime):
        return t.astimezone(dt.UTC).isoformat(timespec="seconds")
    return t.isoformat()


def _param(code: str) -> dict[str, Any]:
    return {
        "coding": [{"system": PARAMETER_SYSTEM, "code": code, "display": PARAMETERS[code]}],
        "text": PARAMETERS[code],
    }


def _threshold(v: float) -> dict[str, Any]:
    return {"value": float(v), "unit": "effort units (0-100)", "system": UCUM, "code": "1"}


def _quantity(v: float, info: MetricInfo | None) -> dict[str, Any]:
    if info is not None and info.unit == "deg":
        return {"value": float(v), "unit": "deg", "system": UCUM, "code": "deg"}
    return {
        "value": float(v),
        "unit": (info.unit if info and info.unit not in ("", "%") else "1"),
        "system": UCUM,
        "code": "1",
    }


def _metric_code(name: str, label: str) -> dict[str, Any]:
    return {"coding": [{"system": METRIC_SYSTEM, "code": name, "display": label}], "text": label}


def _sampled(values: np.ndarray, period_s: float) -> dict[str, Any]:
    data = " ".join(f"{v:.2f}" if math.isfinite(v) else "E" for v in values)
    return {
        "origin": {"value": 0, "unit": "deg", "system": UCUM, "code": "deg"},
        "period": round(period_s * 1000.0, 6),
        "dimensions": 1,
        "data": data,
    }


class _Bundle:
    def __init__(self, report: Report):
        self.report = report
        self.entries: list[dict[str, Any]] = []

    def url(self, key: str) -> str:
        return f"urn:uuid:{uuid.uuid5(_NS, f'{self.report.patient_code}|{key}')}"

    def add(self, key: str, resource: dict[str, Any]) -> str:
        full = self.url(key)
        self.entries.append({"fullUrl": full, "resource": resource})
        return full


def _pair_components(task: str, biceps: float, triceps: float) -> list[dict[str, Any]]:
    return [
        {"code": _param("biceps-threshold"), "valueQuantity": _threshold(biceps)},
        {"code": _param("triceps-threshold"), "valueQuantity": _threshold(triceps)},
        {"code": _param("task"), "valueString": task},
    ]


def _observation(
    code: dict[str, Any],
    patient: str,
    device: str,
    period: dict[str, str],
    value: dict[str, Any],
    comps: list[dict[str, Any]],
) -> dict[str, Any]:
    """An activity Observation of the patient with the device (over ``period`` when known):
    ``value`` (its ``value[x]``, or none) and the components."""
    return {
        "resourceType": "Observation",
        "status": "final",
        "category": [
            {
                "coding": [
                    {"system": OBSERVATION_CATEGORY, "code": "activity", "display": "Activity"}
                ]
            }
        ],
        "code": code,
        "subject": _ref(patient),
        "device": _ref(device),
        **({"effectivePeriod": period} if period else {}),
        **value,
        "component": comps,
    }


def _pair_observation(
    t: TaskReport, p: PairEvidence, patient: str, device: str, period: dict[str, str]
) -> dict[str, Any]:
    infos = {i.name: i for i in t.metrics}
    comps = _pair_components(t.task, p.biceps, p.triceps)
    comps.append(
        {
            "code": _metric_code("episodes", "Episodes recorded at the pair"),
            "valueInteger": p.episodes,
        }
    )
    for name, v in p.metrics.items():
        info = infos.get(name)
        label = info.label if info else name
        for suffix, x in (("", v.mean), (".ci_low", v.ci_low), (".ci_high", v.ci_high)):
            if x is None:
                continue
            what = {"": "", ".ci_low": " (95% interval, low)", ".ci_high": " (95% interval, high)"}[
                suffix
            ]
            comps.append(
                {
                    "code": _metric_code(name + suffix, label + what),
                    "valueQuantity": _quantity(x, info),
                }
            )
    return _observation(
        _metric_code("pair-metrics", "Outcome metrics at one EMG threshold pair"),
        patient,
        device,
        period,
        {},
        comps,
    )


def _trace_observation(
    task: str, tr: Trace, patient: str, device: str, period: dict[str, str]
) -> dict[str, Any]:
    assert tr.period_s is not None
    comps = _pair_components(task, tr.biceps, tr.triceps)
    for suffix, values, what in (("ci_low", tr.lo, "low"), ("ci_high", tr.hi, "high")):
        comps.append(
            {
                "code": _metric_code(
                    f"elbow-angle-trace.{suffix}", f"Elbow angle, 95% interval {what}"
                ),
                "valueSampledData": _sampled(values, tr.period_s),
            }
        )
    return _observation(
        _metric_code(
            "elbow-angle-trace", f"Mean elbow angle over the episodes at the pair ({tr.episodes})"
        ),
        patient,
        device,
        period,
        {"valueSampledData": _sampled(tr.mean, tr.period_s)},
        comps,
    )


def _preference_observation(
    task: str, p: PreferenceLine, patient: str, device: str
) -> dict[str, Any]:
    """What the patient said of two recorded pairs: a survey Observation whose value says
    which felt better (or both about the same), the two pairs as components."""
    comps = [{"code": _param("task"), "valueString": task}]
    for role, pair in (("better", p.better), ("worse", p.worse)):
        said = ("first" if role == "better" else "second") if p.same else role
        for muscle, v in (("biceps", pair[0]), ("triceps", pair[1])):
            comps.append(
                {
                    "code": _metric_code(
                        f"preference.{role}.{muscle}-threshold",
                        f"{muscle.capitalize()} EMG threshold of the {said} pair",
                    ),
                    "valueQuantity": _threshold(v),
                }
            )
    said = (
        "The two pairs felt about the same"
        if p.same
        else "The first pair felt better than the second"
    )
    out: dict[str, Any] = {
        "resourceType": "Observation",
        "status": "final",
        "category": [
            {"coding": [{"system": OBSERVATION_CATEGORY, "code": "survey", "display": "Survey"}]}
        ],
        "code": _metric_code(
            "pair-preference", "Which of two EMG threshold pairs felt better to the patient"
        ),
        "subject": _ref(patient),
        "device": _ref(device),
        "effectiveDateTime": _when(p.at),
        "valueCodeableConcept": {
            "coding": [
                {"system": METRIC_SYSTEM, "code": "same" if p.same else "better", "display": said}
            ],
            "text": said,
        },
        "component": comps,
    }
    return out  # its note stays in exotune: typed text is never exported (README)


def _score(value: float) -> dict[str, Any]:
    """A score on the objective's scale (dimensionless)."""
    return {"value": float(value), "unit": "score", "system": UCUM, "code": "1"}


def _recommender_device(version: str) -> dict[str, Any]:
    return {
        "resourceType": "Device",
        "status": "active",
        "deviceName": [{"name": "exotune recommender", "type": "user-friendly-name"}],
        "type": {"text": "Software: threshold recommendation from the recorded sessions (exotune)"},
        "version": [{"value": version}],
    }


def _model_device(m: ModelInfo, version: str) -> dict[str, Any]:
    return {
        "resourceType": "Device",
        "identifier": [
            {"system": MODEL_SYSTEM, "value": str(m.id)},
            {"system": ARTIFACT_SYSTEM, "value": m.artifact_sha256},
        ],
        "status": "active",
        "deviceName": [{"name": f"exotune model {m.id} ({m.scope})", "type": "user-friendly-name"}],
        "type": {
            "text": "Software: offline reinforcement-learning threshold recommender (exotune)"
        },
        "version": [{"value": version}],
    }


def bundle(report: Report, *, traces: bool = False) -> dict[str, Any]:
    """The FHIR R4B collection bundle of ``report`` (collected with all traces if ``traces``)."""
    b = _Bundle(report)
    patient = b.add(
        "patient",
        {
            "resourceType": "Patient",
            "identifier": [{"system": PATIENT_SYSTEM, "value": report.patient_code}],
        },
    )
    myopro: dict[str, Any] = {
        "resourceType": "Device",
        "status": "active",
        "manufacturer": "Myomo",
        "deviceName": [{"name": "MyoPro 2", "type": "manufacturer-name"}],
        "modelNumber": "MyoPro 2",
        "type": {"text": "Myoelectric powered elbow orthosis"},
        "patient": _ref(patient),
    }
    if report.device_serial:
        myopro["serialNumber"] = report.device_serial
    if report.device_side in SIDES:
        code, display = SIDES[report.device_side]
        myopro["property"] = [
            {
                "type": {"text": "side"},
                "valueCode": [
                    {
                        "coding": [{"system": SNOMED, "code": code, "display": display}],
                        "text": display.lower(),
                    }
                ],
            }
        ]
    device = b.add("device", myopro)
    recommender = None  # exotune's software Device, added with the first recommendation
    clinician = None  # the signed-in user's Practitioner, added with the first request
    models: dict[int, tuple[str, list[str], ModelInfo]] = {}
    for t in report.tasks:
        if t.model is not None and t.model.id not in models:
            models[t.model.id] = (
                b.add(f"model/{t.model.id}", _model_device(t.model, report.version)),
                [],
                t.model,
            )
    for t in report.tasks:
        period = {}
        if t.sessions:
            period = {"start": _when(t.sessions[0].date), "end": _when(t.sessions[-1].date)}
        obs = {
            p.pair: b.add(
                f"obs/{t.task}/{p.biceps:g}/{p.triceps:g}",
                _pair_observation(t, p, patient, device, period),
            )
            for p in t.pairs
        }
        if traces:
            done: set[tuple[float, float]] = set()
            for tr in t.traces:  # a substituted trace is its recorded pair's, exported as that
                pair = (tr.biceps, tr.triceps)
                if tr.period_s is None or tr.substituted or pair in done:
                    continue
                done.add(pair)
                b.add(
                    f"trace/{t.task}/{tr.biceps:g}/{tr.triceps:g}",
                    _trace_observation(t.task, tr, patient, device, period),
                )
        for pref in t.preferences:  # the newest, as the report lists them
            b.add(f"preference/{pref.id}", _preference_observation(t.task, pref, patient, device))
        r = t.recommendation
        if r is None:
            continue
        params = [
            {
                "code": _param("biceps-threshold"),
                "valueQuantity": _threshold(r["biceps_threshold"]),
            },
            {
                "code": _param("triceps-threshold"),
                "valueQuantity": _threshold(r["triceps_threshold"]),
            },
            {"code": _param("task"), "valueCodeableConcept": {"text": t.task}},
        ]
        if r.get("confidence") is not None:
            params.append(
                {
                    "code": _param("confidence"),
                    "valueQuantity": {
                        "value": float(r["confidence"]),
                        "unit": "1",
                        "system": UCUM,
                        "code": "1",
                    },
                }
            )
        conf = t.confirmation
        if conf is not None:
            params.append(
                {
                    "code": _param("confirmation"),
                    "valueCodeableConcept": {
                        "coding": [
                            {"system": CONFIRMATION_SYSTEM, "code": conf["status"]},
                        ],
                        "text": conf["message"],
                    },
                }
            )
        if recommender is None:
            recommender = b.add("recommender", _recommender_device(report.version))
        if clinician is None and report.author is not None and report.author.clinician:
            clinician = b.add(
                "practitioner",
                {
                    "resourceType": "Practitioner",
                    "identifier": [{"system": USER_SYSTEM, "value": report.author.name}],
                    "active": True,
                    "name": [{"text": report.author.name}],
                },
            )
        score = r.get("score")
        if score and score.get("mean") is not None:
            params.append(
                {"code": _param("expected-score"), "valueQuantity": _score(score["mean"])}
            )
            if score.get("ci_low") is not None and score.get("ci_high") is not None:
                params.append(
                    {
                        "code": _param("expected-score-range"),
                        "valueRange": {
                            "low": _score(score["ci_low"]),
                            "high": _score(score["ci_high"]),
                        },
                    }
                )
        request: dict[str, Any] = {
            "resourceType": "DeviceRequest",
            "status": "active",
            "intent": "proposal",
            "codeReference": _ref(device),
            "subject": _ref(patient),
            "requester": _ref(recommender),
            "authoredOn": _when(r.get("created_at") or report.generated_at),
            "parameter": params,
        }
        if clinician is not None:
            request["performer"] = _ref(clinician)
        ev = t.recommended_evidence
        if ev is not None and ev.pair in obs:
            request["supportingInfo"] = [_ref(obs[ev.pair])]
        url = b.add(f"request/{t.task}", request)
        if t.model is not None:  # the model's provenance covers what it was trained beside
            models[t.model.id][1].append(url)
    for model_url, targets, m in models.values():
        if not targets:
            continue
        prov: dict[str, Any] = {
            "resourceType": "Provenance",
            "target": [_ref(u) for u in targets],
            "occurredDateTime": _when(m.created_at),
            "recorded": _when(report.generated_at),
            "agent": [
                {
                    "type": {
                        "coding": [
                            {
                                "system": PARTICIPANT_TYPE,
                                "code": "assembler",
                                "display": "Assembler",
                            }
                        ]
                    },
                    "who": {**_ref(model_url), "display": f"exotune model {m.id}"},
                }
            ],
        }
        if m.dataset_sha256:
            prov["entity"] = [
                {
                    "role": "source",
                    "what": {
                        "identifier": {"system": DATASET_SYSTEM, "value": m.dataset_sha256},
                        "display": f"the {m.n_episodes or ''} episodes model {m.id} was trained on".replace(
                            "  ", " "
                        ),
                    },
                }
            ]
        b.add(f"provenance/{m.id}", prov)
    return {
        "resourceType": "Bundle",
        "type": "collection",
        "timestamp": _when(report.generated_at),
        "entry": b.entries,
    }
