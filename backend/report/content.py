"""The report's words and table cells, shared by the PDF and the HTML page (one wording)."""

from __future__ import annotations

import datetime as dt

from backend.report.collect import (
    Comparison,
    Gains,
    MetricInfo,
    PairEvidence,
    Report,
    ReportSession,
    TaskReport,
    Value,
)
from backend.report.figures import fmt_pair
from backend.report.fonts import isolate

TITLE = "Fitting report: MyoPro 2 EMG thresholds"
#: Sessions listed per task; the rest are counted (one page per task).
SESSION_ROWS = 10
#: Session notes shown per task, and the characters of each (the rest is in exotune).
NOTE_ROWS = 4
NOTE_CHARS = 240
HOME_TITLE = "Settings to set at home"
#: The last lines of the report: the clinician signs and dates the paper copy.
SIGNATURE_LABELS = ("Signature", "Date")


def plural(n: int, word: str) -> str:
    return f"{n} {word}" + ("" if n == 1 else "s")


def fmt_date(d: dt.date | dt.datetime) -> str:
    if isinstance(d, dt.datetime):
        return d.astimezone(dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    return d.isoformat()


def fmt_value(v: Value | None, info: MetricInfo) -> str:
    if v is None or v.mean is None:
        return "n/a"
    s = f"{v.mean * info.scale:.{info.digits}f}"
    if v.ci_low is not None and v.ci_high is not None:
        s += f" [{v.ci_low * info.scale:.{info.digits}f}, {v.ci_high * info.scale:.{info.digits}f}]"
    return s


def fmt_change(c: Comparison) -> str:
    d = c.change
    if d is None:
        return ""
    s = f"{d * c.info.scale:+.{c.info.digits}f}"
    if float(s) == 0:  # too small to show at the metric's digits: no sign, no verdict
        return "no difference"
    better = c.better
    return s + ("" if better is None else " (better)" if better else " (worse)")


def metric_label(info: MetricInfo) -> str:
    return (
        f"{info.label} ({info.unit})" if info.unit and info.unit not in info.label else info.label
    )


def headline(t: TaskReport) -> str:
    r = t.recommendation
    if r is None:
        return "No recommendation yet"
    return f"Recommended: biceps {r['biceps_threshold']:g}, triceps {r['triceps_threshold']:g}"


def recommendation_lines(t: TaskReport) -> list[str]:
    """What to know about the recommendation, one sentence a line."""
    r = t.recommendation
    if r is None:
        return [
            "No model has been trained for this task yet, so exotune recommends nothing. "
            "Train a model (Training & models) and print the report again."
        ]
    lines = []
    conf = r.get("confidence")
    if conf is not None:
        definition = (r.get("definitions") or {}).get("confidence")
        lines.append(
            f"Confidence {conf:.0%}" + (f": {definition.rstrip('.')}." if definition else ".")
        )
    support = r.get("support") or {}
    if support.get("never_recorded"):
        near = support.get("nearest_recorded")
        lines.append(
            "This pair was never recorded"
            + (
                f"; the nearest recorded pair is {fmt_pair(tuple(near))} "
                f"({support.get('distance', 0):.1f} threshold units away, "
                f"{support.get('episodes_at_nearest') or 0} episodes)."
                if near
                else "."
            )
        )
    else:
        lines.append(
            f"Recorded at this pair: {plural(support.get('episodes_there', 0), 'episode')}."
        )
    if t.flags:
        lines.append("To keep in mind: " + "; ".join(t.flags) + ".")
    if r.get("stale"):
        lines.append(
            "The patient's data changed after this model was trained: train again before relying on it."
        )
    alts = r.get("alternatives") or []
    if alts:
        lines.append(
            "Alternatives: "
            + ", ".join(fmt_pair((a["biceps_threshold"], a["triceps_threshold"])) for a in alts)
            + "."
        )
    return lines


def current_line(t: TaskReport) -> str:
    c = t.current
    if c is None:
        return "No setting has been recorded as applied for this task yet: nothing to compare with."
    return (
        f"Last applied: biceps {c.biceps:g}, triceps {c.triceps:g} on {fmt_date(c.at)} "
        f"by {c.by} ({c.source})."
    )


def evidence_note(ev: PairEvidence | None, pair: tuple[float, float] | None, role: str) -> str:
    """Says so when a pair's numbers are its nearest recorded pair's."""
    if ev is None or pair is None or ev.pair == pair:
        return ""
    return (
        f"The {role} pair {fmt_pair(pair)} was never recorded: its column shows the nearest "
        f"recorded pair {fmt_pair(ev.pair)} ({ev.episodes} episodes)."
    )


def _column(role: str, pair: tuple[float, float] | None, ev: PairEvidence | None) -> str:
    """A column named by its pair, and by the pair measured when that one was never recorded."""
    if pair is None or ev is None:
        return role
    head = f"{role} {fmt_pair(pair)}"
    return head if ev.pair == pair else f"{head} (measured at {fmt_pair(ev.pair)})"


def comparison_header(t: TaskReport) -> list[str]:
    return [
        "Metric (per pair, mean over its episodes)",
        _column("Last applied", t.current_pair, t.current_evidence),
        _column("Recommended", t.recommended_pair, t.recommended_evidence),
        "Change",
    ]


def comparison_rows(t: TaskReport) -> list[list[str]]:
    return [
        [
            metric_label(c.info),
            fmt_value(c.current, c.info),
            fmt_value(c.recommended, c.info),
            fmt_change(c),
        ]
        for c in t.comparison
    ]


def comparison_notes(t: TaskReport) -> list[str]:
    notes = [
        evidence_note(t.current_evidence, t.current_pair, "last applied"),
        evidence_note(t.recommended_evidence, t.recommended_pair, "recommended"),
    ]
    if any(c.recommended is not None and c.recommended.ci_low is not None for c in t.comparison):
        notes.append("Brackets: 95% interval.")
    return [n for n in notes if n]


SESSION_HEADER = ["Session", "Recorded", "Episodes", "Gains (B/T)", "Trained on"]


def fmt_gains(gains: Gains) -> str:
    """``1.5/2``; a gain the file did not give is "n/a"; both missing: "not recorded"."""
    if gains == (None, None):
        return "not recorded"
    return "/".join("n/a" if g is None else f"{g:g}" for g in gains)


def session_gains(s: ReportSession) -> str:
    return "; ".join(fmt_gains(g) for g in s.gains) or "not recorded"


def session_rows(t: TaskReport) -> tuple[list[list[str]], str]:
    """Rows (``SESSION_HEADER``) and a line about the rows left out."""
    rows = [
        [
            f"#{s.id}",
            fmt_date(s.date) + ("" if s.dated else " (uploaded)"),
            str(s.episodes),
            session_gains(s),
            "" if s.in_model is None else ("yes" if s.in_model else "no"),
        ]
        for s in t.sessions
    ]
    if len(rows) <= SESSION_ROWS:
        return rows, ""
    rest = t.sessions[SESSION_ROWS - 1 :]
    return rows[: SESSION_ROWS - 1], (
        f"and {len(rest)} more sessions from {fmt_date(rest[0].date)} to {fmt_date(rest[-1].date)}"
    )


def sessions_summary(t: TaskReport) -> str:
    if not t.sessions:
        return "No sessions."
    n = sum(s.episodes for s in t.sessions)
    first, last = t.sessions[0].date, t.sessions[-1].date
    span = fmt_date(first) if first == last else f"{fmt_date(first)} to {fmt_date(last)}"
    return (
        f"{plural(len(t.sessions), 'session')}, {plural(n, 'episode')}, "
        f"{plural(len(t.pairs), 'threshold pair')}, {span}."
    )


def _note(text: str) -> str:
    """A typed note on one line, shortened to ``NOTE_CHARS``, its script kept apart."""
    text = " ".join(text.split())
    if len(text) > NOTE_CHARS:
        text = text[: NOTE_CHARS - 1].rstrip() + "… (the whole note is in exotune)"
    return isolate(text)


def note_lines(t: TaskReport) -> list[str]:
    """The notes typed with the task's sessions, newest first, each shortened to ``NOTE_CHARS``."""
    noted = [s for s in reversed(t.sessions) if s.notes]
    lines = []
    for s in noted[:NOTE_ROWS]:
        lines.append(f"Session #{s.id}, {fmt_date(s.date)}: {_note(s.notes or '')}")
    if len(noted) > NOTE_ROWS:
        lines.append(f"and notes of {plural(len(noted) - NOTE_ROWS, 'earlier session')}")
    return lines


PREFERENCES_TITLE = "What the patient felt"


def preference_lines(t: TaskReport) -> list[str]:
    """The patient's preferences of the task, newest first: which of two pairs felt better
    (or about the same), the note, who recorded it and when; the rest counted."""
    lines = []
    for p in t.preferences:
        a, b = (f"biceps {x[0]:g} / triceps {x[1]:g}" for x in (p.better, p.worse))
        said = f"{a} and {b} felt about the same" if p.same else f"{a} felt better than {b}"
        note = f" ({_note(p.note)})" if p.note else ""
        lines.append(f"{fmt_date(p.at)}: {said}{note}; recorded by {isolate(p.by)}.")
    if t.preferences_total > len(t.preferences):
        lines.append(f"and {plural(t.preferences_total - len(t.preferences), 'earlier one')}")
    return lines


def _sentence(message: str) -> str:
    return message[:1].upper() + message[1:] + ("" if message.endswith(".") else ".")


def home_lines(t: TaskReport) -> tuple[str, list[str]]:
    """The box "Settings to set at home": the pair in large type, then one sentence a line
    (its confirmation in the recommendation's own words, the gains recorded with it)."""
    r = t.recommendation
    if r is None:
        return "Nothing to set yet", ["exotune has no recommendation for this task yet."]
    pair = t.recommended_pair
    assert pair is not None
    conf = t.confirmation
    head = f"Biceps threshold {pair[0]:g} · triceps threshold {pair[1]:g}"
    if conf is not None and conf["status"] != "confirmed":
        head = "To confirm first: " + head[0].lower() + head[1:]
    lines = []
    if conf is not None:
        lines.append(_sentence(str(conf["message"])))
        best = conf.get("best_recorded")
        if conf["status"] != "confirmed" and best:
            lines.append(
                "Until then, the best recorded pair is biceps "
                f"{best['biceps_threshold']:g} / triceps {best['triceps_threshold']:g} "
                f"({plural(best['episodes'], 'episode')})."
            )
    if len(t.recommended_gains) == 1 and t.recommended_gains[0] != (None, None):
        b, tr = t.recommended_gains[0]
        lines.append(
            "Gains as recorded at this pair: "
            f"biceps {'not recorded' if b is None else f'{b:g}'}, "
            f"triceps {'not recorded' if tr is None else f'{tr:g}'}."
        )
    elif t.recommended_gains:
        lines.append(
            "Gains recorded at this pair (biceps/triceps): "
            + "; ".join(fmt_gains(g) for g in t.recommended_gains)
            + "."
        )
    return head, lines


def device_line(report: Report) -> str:
    """The patient's MyoPro: the arm it is fitted to and its serial number."""
    side = report.device_side
    arm = (
        "arm not recorded"
        if side is None
        else f"fitted to the {side} arm"
        + (
            " (as the recordings say; not entered on the patient page)"
            if report.device_side_recorded
            else ""
        )
    )
    serial = (
        f"serial number {isolate(report.device_serial)}"
        if report.device_serial
        else "serial number not recorded"
    )
    return f"Device: MyoPro 2, {arm}, {serial}."


def side_note(report: Report, t: TaskReport) -> str:
    """Sessions recorded on the other side than the one entered for the patient's device."""
    if report.device_side is None or report.device_side_recorded:
        return ""
    other = [s for s in t.sessions if s.side and s.side != report.device_side]
    if not other:
        return ""
    ids = ", ".join(f"#{s.id}" for s in other)
    return (
        f"{'Session' if len(other) == 1 else 'Sessions'} {ids} of this task "
        f"{'was' if len(other) == 1 else 'were'} recorded on the {other[0].side} side, "
        f"not the {report.device_side} arm the device is fitted to."
    )


def author_line(report: Report) -> str:
    a = report.author
    if a is None:
        return "Prepared by: not recorded."
    if a.clinician:
        return f"Prepared by {isolate(a.name)} (signed in to exotune)."
    return f"Prepared through {isolate(a.name)}, not by a signed-in clinician."


def signature_clinician(report: Report) -> str:
    a = report.author
    return f"Clinician: {isolate(a.name)}" if a is not None and a.clinician else "Clinician:"


def applied_rows(t: TaskReport) -> tuple[list[list[str]], str]:
    rows = [[fmt_date(a.at), fmt_pair((a.biceps, a.triceps)), a.source, a.by] for a in t.applied]
    more = t.applied_total - len(rows)
    return rows, (f"and {more} earlier settings" if more > 0 else "")


def method_text(t: TaskReport) -> str:
    base = (
        "exotune learns from the sessions already recorded with this patient; nothing was tried "
        "on the patient to make this report. Each episode was recorded at one pair of biceps and "
        "triceps thresholds. "
    )
    r = t.recommendation
    if r is not None and r.get("estimator") == "surrogate" and r.get("method"):
        return (
            base
            + str(r["method"])
            + (
                " The table compares the recorded outcomes of the last applied and the recommended "
                "pair; the traces show the elbow angle recorded at each."
            )
        )
    if t.recommendation is None or t.model is None:
        return base + (
            "The evidence shows, per recorded pair, the mean over its episodes of each metric. "
            "A recommendation appears once a model is trained on these episodes."
        )
    m = t.model
    reps = f"{m.replicates} independently trained copies" if m.replicates else "several copies"
    return base + (
        "A reinforcement-learning model (Mixed Q-Functionals, one agent per muscle) was trained "
        f"offline on {m.n_episodes or 'the'} episodes to predict, for every pair on the threshold "
        "grid inside the recorded range, how well the patient's efforts would match the "
        f"thresholds ({m.reward or 'paper'} reward). The recommended pair is the one with the "
        f"highest predicted value, averaged over {reps} of the model; the confidence says how many "
        "copies chose a pair near it. The table compares the recorded outcomes of the last "
        "applied and the recommended pair; the traces show the elbow angle recorded at each."
    )


def provenance_lines(report: Report, t: TaskReport) -> list[str]:
    lines = [f"exotune {report.version}; generated {fmt_date(report.generated_at)}."]
    m = t.model
    if m is not None:
        lines.append(
            f"Model {m.id} (scope {m.scope}, trained {fmt_date(m.created_at)}"
            + (f", {m.steps} steps" if m.steps else "")
            + (", stale" if m.stale else "")
            + ")."
        )
        if m.dataset_sha256:
            lines.append(f"Dataset fingerprint (SHA-256): {m.dataset_sha256}")
        lines.append(f"Model artifact (SHA-256): {m.artifact_sha256}")
    else:
        lines.append("No model.")
    return lines


def subtitle(report: Report, t: TaskReport) -> str:
    code, task = isolate(report.patient_code), isolate(t.task)
    return f"Patient {code} · task {task} · {fmt_date(report.generated_at)}"
