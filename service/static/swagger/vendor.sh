#!/usr/bin/env bash
# Re-vendor Swagger UI (the /docs page's assets) from the npm registry: the pinned version of
# swagger-ui-dist, checked against its pinned integrity, unpacked into this directory.
# Usage: bash service/static/swagger/vendor.sh [VERSION INTEGRITY]   (needs npm, tar, python3)
# To upgrade: `npm view swagger-ui-dist@5 version dist.integrity`, pass both, commit the result
# and update the pins below.
set -euo pipefail
VERSION="${1:-5.36.0}"
INTEGRITY="${2:-sha512-Lt6/Kb0gXmLdiabLhvso4VdJP9V7qJWB0zh0gzeXUV3+CMOTzMmvpJRSXN7EAjfwixwmoi9ezDbLHiexC7lA9A==}"
# the files the page needs, with the licences of Swagger UI and of what its bundle contains
FILES=(swagger-ui-bundle.js swagger-ui.css favicon-32x32.png LICENSE NOTICE
       swagger-ui-bundle.js.LICENSE.txt)

here="$(cd "$(dirname "$0")" && pwd)"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
cd "$work"
npm pack --silent "swagger-ui-dist@$VERSION" >/dev/null
tarball="swagger-ui-dist-$VERSION.tgz"
got="$(python3 -c 'import base64, hashlib, sys
print("sha512-" + base64.b64encode(hashlib.sha512(open(sys.argv[1], "rb").read()).digest()).decode())' "$tarball")"
if [ "$got" != "$INTEGRITY" ]; then
  echo "integrity mismatch for swagger-ui-dist@$VERSION: expected $INTEGRITY, got $got" >&2
  exit 1
fi
tar xzf "$tarball"
for f in "${FILES[@]}"; do
  cp "package/$f" "$here/$f"
done
printf 'swagger-ui-dist %s %s\n' "$VERSION" "$INTEGRITY" >"$here/VERSION"
echo "vendored swagger-ui-dist@$VERSION into $here"
