#!/usr/bin/env bash
# Re-vendor three.js into service/static/vendor/three/ from tests/js/node_modules/three
# (the version pinned in tests/js/package.json). Keeps npm's layout so the relative imports
# inside examples/jsm resolve; pages map the bare specifier "three" with an import map:
#   {"imports": {"three": "<prefix>/build/three.module.js", "three/addons/": "<prefix>/examples/jsm/"}}
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
src="$here/node_modules/three"
dst="$here/../../service/static/vendor/three"
[ -d "$src" ] || (cd "$here" && npm install --no-audit --no-fund --silent)
rm -rf "$dst"
mkdir -p "$dst/build" "$dst/examples/jsm/loaders" "$dst/examples/jsm/utils" "$dst/examples/jsm/controls"
cp "$src/LICENSE" "$dst/LICENSE"
cp "$src/build/three.module.js" "$src/build/three.core.js" "$dst/build/"
cp "$src/examples/jsm/loaders/GLTFLoader.js" "$dst/examples/jsm/loaders/"
cp "$src/examples/jsm/utils/BufferGeometryUtils.js" "$src/examples/jsm/utils/SkeletonUtils.js" "$dst/examples/jsm/utils/"
cp "$src/examples/jsm/controls/OrbitControls.js" "$dst/examples/jsm/controls/"
version="$(node -p "require('$src/package.json').version")"
cat > "$dst/VERSION" <<EOV
three $version (npm), vendored by tests/js/vendor_three.sh; MIT licence, see LICENSE.
Import map: {"three": ".../vendor/three/build/three.module.js", "three/addons/": ".../vendor/three/examples/jsm/"}
EOV
echo "vendored three $version into $dst"
