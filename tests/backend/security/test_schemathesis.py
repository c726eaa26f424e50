"""Attack inputs: schemathesis generates requests for every operation of the OpenAPI schema,
signed in as a throwaway admin, and checks each answer by name:

- ``not_a_server_error``: no 5xx;
- ``status_code_conformance``: the status is documented for the operation;
- ``content_type_conformance``: the content type is the documented one;
- ``response_schema_conformance``: the body matches the documented schema.

``EXOTUNE_SCHEMATHESIS_EXAMPLES`` (default 30) examples per operation; the test
asserts that at least 1,000 requests were sent in all.
"""

from __future__ import annotations

import os

import pytest
import schemathesis
from hypothesis import HealthCheck, Phase, given
from hypothesis import settings as hsettings
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    response_schema_conformance,
    status_code_conformance,
)

from tests.conftest import session_headers

CHECKS = [
    not_a_server_error,
    status_code_conformance,
    content_type_conformance,
    response_schema_conformance,
]
EXAMPLES = int(os.environ.get("EXOTUNE_SCHEMATHESIS_EXAMPLES", "30"))
MIN_REQUESTS = 1000


@pytest.mark.slow
def test_generated_requests_get_documented_answers_and_no_5xx(app, database, stored, make_user):
    make_user("admin", "fuzzer")
    auth = session_headers(database, "fuzzer")
    schema = schemathesis.openapi.from_asgi("/api/v1/openapi.json", app)
    sent = 0
    statuses: dict[int, int] = {}
    failures: list[str] = []
    operations = [result.ok() for result in schema.get_all_operations()]
    assert len(operations) > 30

    for op in operations:
        logout = op.label.endswith("/auth/logout")

        @hsettings(
            max_examples=EXAMPLES,
            deadline=None,
            derandomize=True,
            database=None,
            phases=[Phase.explicit, Phase.generate],  # no shrinking: report and go on
            suppress_health_check=list(HealthCheck),
        )
        @given(case=op.as_strategy())
        def run(case) -> None:  # noqa: ANN001
            nonlocal sent
            sent += 1
            # signing out would end the fuzzer's sign-in: those calls get one of their own
            # (run() is called right below, inside this iteration: B023 does not apply)
            headers = session_headers(database, "fuzzer") if logout else auth  # noqa: B023
            response = case.call(headers=headers)
            statuses[response.status_code] = statuses.get(response.status_code, 0) + 1
            case.validate_response(response, checks=CHECKS)

        try:
            run()
        except (Exception, BaseExceptionGroup) as exc:  # noqa: BLE001 - collect them all
            failures.append(f"{op.label}: {str(exc)[:1500]}")

    print(
        f"schemathesis {schemathesis.SCHEMATHESIS_VERSION}: {sent} requests, "
        f"{len(operations)} operations, statuses {dict(sorted(statuses.items()))}"
    )
    assert not failures, "\n\n".join(failures)
    assert sent >= MIN_REQUESTS
    # signed in, the generator gets past the guard: most answers are not 401/403
    assert statuses.get(401, 0) + statuses.get(403, 0) < sent // 20
    assert sum(n for code, n in statuses.items() if code < 300) > sent // 10
