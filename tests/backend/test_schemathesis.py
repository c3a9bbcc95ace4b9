"""Property-based API testing with schemathesis 4 against `/openapi.json`, signed in as a therapist.

For every operation in the document (every part's routes), generated requests - valid ones and ones that
break the schema - must never produce a 5xx, and every response must match the documented status codes,
content type, headers and schema; requests that break the schema must be rejected. The number of examples
per operation and mode is bounded so the whole run stays well under a minute.

The operations are driven through `APIOperation.as_strategy()` in an ordinary test (rather than
`schemathesis.pytest.from_fixture`), so that the suite's per-test database fixtures apply unchanged.
"""
from __future__ import annotations

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from hypothesis.errors import Unsatisfiable
from schemathesis import GenerationMode
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi import checks as oc

MAX_EXAMPLES = 10
CHECKS = [
    not_a_server_error,
    oc.status_code_conformance,
    oc.content_type_conformance,
    oc.response_schema_conformance,
    oc.response_headers_conformance,
    oc.negative_data_rejection,
]


def _operations(app):
    schema = schemathesis.openapi.from_asgi("/openapi.json", app)
    ops = []
    for result in schema.get_all_operations():
        ops.append(result.ok())
    return ops


def test_openapi_document_lists_the_contract_routes(app):
    paths = {op.path for op in _operations(app)}
    for path in ("/api/v1/auth/token", "/api/v1/users/me", "/api/v1/patients", "/api/v1/patients/{patient_id}",
                 "/api/v1/patients/{patient_id}/plans", "/healthz"):
        assert path in paths


@pytest.mark.parametrize("mode", [GenerationMode.POSITIVE, GenerationMode.NEGATIVE], ids=str)
def test_api_never_fails_and_conforms(app, client, therapist_headers, make_patient, mode):
    make_patient(therapist_headers)  # so that generated ids sometimes hit a real record
    failures = []
    for operation in _operations(app):

        @given(case=operation.as_strategy(generation_mode=mode))
        @settings(max_examples=MAX_EXAMPLES, deadline=None, database=None, derandomize=True,
                  suppress_health_check=list(HealthCheck))
        def run(case):
            headers = dict(therapist_headers)
            headers.update(case.headers or {})
            case.call_and_validate(headers=headers, checks=CHECKS)

        try:
            run()
        except Unsatisfiable:  # negative mode, and nothing in the operation can be made invalid
            continue
        except Exception as exc:  # noqa: BLE001 - collect every operation's failure, then report them all
            failures.append(f"{operation.method.upper()} {operation.path}: {exc}")
    assert not failures, "\n\n".join(failures)
