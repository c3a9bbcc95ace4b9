#!/usr/bin/env bash
# Regenerates the web app's API types from the server's OpenAPI document:
#   frontend/openapi.json          the document (python -m backend.api.openapi_doc)
#   frontend/src/generated/api.ts  its TypeScript types (scripts/openapi_ts.py)
#   frontend/src/__tests__/fixtures/meta.json   GET /api/v1/meta's answer, for the web app's unit tests
# Run by scripts/build-frontend.sh before every build and by `make lint`, which fails when the committed
# copies differ from what the server says.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
py="${PYTHON:-$root/.venv/bin/python}"
cd "$root"
mkdir -p frontend/src/generated
tmp="$(mktemp -d "$root/frontend/.gen-api.XXXXXX")"  # on the same file system: mv is a rename
trap 'rm -rf "$tmp"' EXIT
# each file is written to a temporary one and moved over the old only when it differs: a reader (the suite's
# generated-client check, Vitest, a build on the other test process) never sees a half-written file
put() { if cmp -s "$1" "$2"; then rm -f "$1"; else mv -f "$1" "$2"; fi; }
"$py" -m backend.api.openapi_doc "$tmp/openapi.json"
"$py" scripts/openapi_ts.py "$tmp/openapi.json" "$tmp/api.ts"
"$py" -m backend.api.openapi_doc --meta "$tmp/meta.json"     # /meta for the unit tests
put "$tmp/openapi.json" frontend/openapi.json
put "$tmp/api.ts" frontend/src/generated/api.ts
put "$tmp/meta.json" frontend/src/__tests__/fixtures/meta.json
