"""The clinic's record of a patient: the fitting report (PDF or HTML) and the FHIR export.

Tagged ``recommendations``: reading them needs the scope ``recommendations:read``
(``backend/auth/scopes.py``), and ``PatientDep`` audits each call as a read of the patient.
"""

from __future__ import annotations

from typing import Annotated, Literal
from urllib.parse import urlencode

from fastapi import APIRouter, Path, Query, Request
from fastapi.responses import HTMLResponse, Response

from backend.api.deps import PatientDep, SessionDep
from backend.api.responses import FastJSON, content_disposition, errors
from backend.report import collect, fhir, fonts

router = APIRouter(tags=["recommendations"])

FHIR_JSON = "application/fhir+json"


def _actor(request: Request) -> str | None:
    """The caller (``user:3``, ``key:2``), set by the guard: the report names who made it."""
    principal = getattr(request.state, "principal", None)
    return None if principal is None else principal.actor


@router.get(
    "/patients/{patient_id}/report",
    response_class=Response,
    responses={
        200: {
            "content": {"application/pdf": {}, "text/html": {}},
            "description": "the fitting report: a PDF (one page per task), or the same as a page",
        },
        **errors(404, 422),
    },
)
def get_report(
    request: Request,
    patient: PatientDep,
    db: SessionDep,
    task: Annotated[
        str | None, Query(max_length=64, description="one task; default every task")
    ] = None,
    format: Annotated[
        Literal["pdf", "html"], Query(description="pdf, or html for the browser")
    ] = "pdf",
) -> Response:
    """The fitting report: recommendation, changes against the applied pair, evidence, history."""
    from backend.report import html, pdf  # ReportLab on first use, not at start

    report = collect.collect(patient, db=db, task=task, actor=_actor(request))
    if format == "html":
        query = {"format": "pdf", **({"task": task} if task else {})}
        page = html.render(
            report,
            pdf_url="?" + urlencode(query),
            back_url=f"/#/patients/{patient.id}",
            font_url=lambda name: request.app.url_path_for("get_report_font", name=name),
        )
        return HTMLResponse(page)
    return Response(
        pdf.render(report),
        media_type="application/pdf",
        headers={
            "Content-Disposition": content_disposition(
                f"exotune-report-{patient.code}", "pdf", inline=True
            )
        },
    )


@router.get(
    "/report/fonts/{name}",
    response_class=Response,
    responses={
        200: {
            "content": {"font/ttf": {}},
            "description": "a TrueType font of the report (the HTML page's @font-face)",
        },
        **errors(422),
    },
)
def get_report_font(
    name: Annotated[fonts.FontFile, Path(description="the font file")],
) -> Response:
    """One of the fonts the report embeds, for the HTML page (licences in the repository)."""
    return Response(
        (fonts.DIR / name).read_bytes(),
        media_type="font/ttf",
        headers={"Cache-Control": "private, max-age=604800"},
    )


@router.get(
    "/patients/{patient_id}/fhir",
    response_class=FastJSON,
    responses={
        200: {
            "content": {FHIR_JSON: {}},
            "description": "a FHIR R4B Bundle of type collection",
        },
        **errors(404, 422),
    },
)
def get_fhir(
    request: Request,
    patient: PatientDep,
    db: SessionDep,
    traces: Annotated[
        bool, Query(description="add the mean angle trace of every pair (valueSampledData)")
    ] = False,
) -> FastJSON:
    """The patient as a FHIR R4B Bundle: Patient, Device (with its serial number), the
    signed-in clinician as Practitioner, DeviceRequests, Observations, Provenance."""
    report = collect.collect(patient, db=db, all_traces=traces, actor=_actor(request))
    return FastJSON(fhir.bundle(report, traces=traces), media_type=FHIR_JSON)
