#!/usr/bin/env bash
# Rebuild ../static/viewer.min.js from viewer.js and the versions package-lock.json pins (npm registry).
# The bundle is committed: installing or running printprep needs neither Node.js nor npm.
set -euo pipefail
cd "$(dirname "$0")"
npm ci --no-audit --no-fund --silent
version=$(node -p "JSON.parse(require('fs').readFileSync('node_modules/three/package.json')).version")
node_modules/.bin/esbuild viewer.js --bundle --minify --format=iife --global-name=printprepViewer \
  --legal-comments=inline --target=es2020 --outfile=../static/viewer.min.js \
  --banner:js="/* printprep viewer; three.js ${version} (MIT, see THREE-LICENSE) */"
cp node_modules/three/LICENSE ../static/THREE-LICENSE
echo "three $version" > ../static/VERSIONS
echo "esbuild $(node_modules/.bin/esbuild --version)" >> ../static/VERSIONS
ls -l ../static/viewer.min.js
