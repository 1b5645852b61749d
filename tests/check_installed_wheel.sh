#!/usr/bin/env bash
# The package works outside the repo (issue 18 item 8), run by `make installed` (part of `make test`).
#
# Builds the wheel from a copy of the working tree's files (tracked and untracked, not ignored),
# installs it with --no-deps into a fresh venv in a temporary folder outside the checkout, and runs
# the installed `goalrl` from there: `quickstart --scale smoke`, then `study serve` on the towers it
# made (GET / over HTTP with the right Host, then stop). A module or data file that the wheel lacks
# fails here, where the editable checkout would have hidden it.
#
# Dependencies: the fresh venv sees the project venv's site-packages through a .pth line (a plain
# path, so the editable goalrl's finder there is not loaded); goalrl itself comes from the wheel.
set -euo pipefail

REPO=$(cd "$(dirname "$0")/.." && pwd)
PY=${PYTHON:-$REPO/.venv/bin/python}
TMP=$(mktemp -d "${TMPDIR:-/tmp}/goalrl-wheel.XXXXXX")
SERVER=""
cleanup() {
  if [ -n "$SERVER" ]; then kill "$SERVER" 2>/dev/null || true; wait "$SERVER" 2>/dev/null || true; fi
  rm -rf "$TMP"
}
trap cleanup EXIT
say() { echo "installed-wheel: $*"; }

say "copying the source to $TMP/src"
mkdir "$TMP/src"
(cd "$REPO" && git ls-files -z --cached --others --exclude-standard \
  | while IFS= read -r -d '' f; do [ -f "$f" ] && printf '%s\0' "$f"; done \
  | xargs -0 cp --parents -t "$TMP/src")
"$PY" -m pip wheel "$TMP/src" --no-deps --no-build-isolation -q -w "$TMP/dist" > "$TMP/wheel.log" 2>&1 \
  || { cat "$TMP/wheel.log"; say "building the wheel failed"; exit 1; }
WHEEL=$(ls "$TMP"/dist/goalrl-*.whl)
say "built $(basename "$WHEEL")"

"$PY" -m venv --without-pip "$TMP/venv"
SITE=$("$TMP/venv/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
"$PY" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])' > "$SITE/goalrl-deps.pth"
"$PY" -m pip --python "$TMP/venv/bin/python" install -q --no-deps "$WHEEL"

cd "$TMP"  # nothing of the checkout on sys.path
WHERE=$("$TMP/venv/bin/python" -c 'import goalrl; print(goalrl.__file__)')
case "$WHERE" in "$TMP"/venv/*) ;; *) say "goalrl imported from $WHERE, not the wheel"; exit 1 ;; esac
say "goalrl from $WHERE"

"$TMP/venv/bin/goalrl" quickstart --scale smoke --out "$TMP/demo" --no-progress > "$TMP/quickstart.log" 2>&1 \
  || { cat "$TMP/quickstart.log"; say "quickstart failed"; exit 1; }
test -s "$TMP/demo/report.html" || { say "quickstart wrote no report.html"; exit 1; }
say "quickstart --scale smoke: $(tail -1 "$TMP/quickstart.log")"

PORT=$("$TMP/venv/bin/python" -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
"$TMP/venv/bin/goalrl" study serve --data "$TMP/demo/towers" --db "$TMP/study.db" --port "$PORT" \
  > "$TMP/serve.log" 2>&1 &
SERVER=$!
"$TMP/venv/bin/python" - "$PORT" "$SERVER" <<'PY' || { cat "$TMP/serve.log"; say "study serve failed"; exit 1; }
import http.client, os, sys, time
port, pid = int(sys.argv[1]), int(sys.argv[2])
deadline = time.monotonic() + 60
while True:
    try:
        conn = http.client.HTTPConnection("127.0.0.1", port, timeout=5)
        conn.request("GET", "/", headers={"Host": f"127.0.0.1:{port}"})
        resp = conn.getresponse()
        body = resp.read().decode()
        break
    except OSError:
        if time.monotonic() > deadline or not os.path.exists(f"/proc/{pid}"):
            raise SystemExit("the server never answered")
        time.sleep(0.2)
assert resp.status == 200, (resp.status, body[:200])
assert "<html" in body.lower() and "study" in body.lower(), body[:200]
print(f"installed-wheel: study serve: GET / -> {resp.status}, {len(body)} bytes")
PY
say "ok"
