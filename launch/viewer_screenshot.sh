#!/usr/bin/env bash
# A screenshot of the served web viewer, taken by headless Chromium while the
# PA10 runs in realtime (docs/viewer.md): proof the joint plots and the 3D
# arm show live in a browser.
#
#   launch/viewer_screenshot.sh [out.png] [launch-file] [seconds-into-run]
#
# Needs: target/release/{neuromesh,nm-logger} (cargo build --release -p neuromesh -p nm-logger),
# Debian's chromium (apt install chromium), and playwright-core for node
# (npm install playwright-core, in $PLAYWRIGHT_DIR, default /tmp/shot).
set -euo pipefail
cd "$(dirname "$0")/.."
shot="$(realpath -m "${1:-docs/viewer-screenshot.png}")"
launch="${2:-launch/pa10_dnbc.toml}"
wait_s="${3:-40}"
bin=target/release/neuromesh
pw="${PLAYWRIGHT_DIR:-/tmp/shot}"
[ -x "$bin" ] && [ -x target/release/nm-logger ] || { echo "build first: cargo build --release -p neuromesh -p nm-logger" >&2; exit 2; }
[ -x /usr/bin/chromium ] || { echo "no /usr/bin/chromium: apt install chromium" >&2; exit 2; }
[ -d "$pw/node_modules/playwright-core" ] || { echo "no playwright-core in $pw: (cd $pw && npm install playwright-core)" >&2; exit 2; }
out="$(mktemp -d)"

"$bin" run "$launch" --out "$out" --clock realtime --duration $((wait_s + 20)) --quiet --serve > "$out/run.log" 2>&1 &
launcher=$!
trap 'kill -INT $launcher 2>/dev/null || true; wait $launcher 2>/dev/null || true' EXIT
# Serves on the [viewer] defaults: gRPC 9876, web viewer 9090.
until grep -q 'web viewer: http' "$out/run.log" 2>/dev/null; do
  kill -0 $launcher 2>/dev/null || { cat "$out/run.log"; exit 1; }
  sleep 0.2
done
url="$(grep -o 'http://[^ ]*' "$out/run.log" | head -1)"
echo "web viewer: $url"

cat > "$out/shot.js" <<'EOF'
const { chromium } = require(process.env.PW + '/node_modules/playwright-core');
(async () => {
  const browser = await chromium.launch({
    executablePath: '/usr/bin/chromium',
    args: ['--no-sandbox', '--enable-unsafe-swiftshader', '--use-angle=swiftshader', '--ignore-gpu-blocklist',
           '--disable-background-networking', '--disable-component-update', '--no-first-run'],
  });
  const page = await browser.newPage({ viewport: { width: 1600, height: 1000 } });
  await page.goto(process.env.URL);
  await page.waitForTimeout(Number(process.env.WAIT_MS));
  await page.screenshot({ path: process.env.SHOT });
  await browser.close();
})().catch(e => { console.error(e); process.exit(1); });
EOF
PW="$pw" URL="$url" SHOT="$shot" WAIT_MS=$((wait_s * 1000)) node "$out/shot.js"
echo "screenshot: $shot"
