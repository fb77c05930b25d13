#!/usr/bin/env bash
# Screenshots of the served web viewer, taken by headless Chromium while the
# PA10 runs in realtime (docs/viewer.md): proof the overview, a joint's tab
# and the 3D arm show live in a browser.
#
#   launch/viewer_screenshot.sh [out.png] [launch-file] [seconds-into-run] [WxH] [X,Y=then.png ...]
#
# Saves the page at `seconds-into-run` (default 40) in a WxH viewport
# (default 1280x720), then for each `X,Y=then.png`: clicks at (X, Y) — e.g. a
# tab's title; the viewer is a canvas, so a click goes by position — waits
# 8 s and saves again:
#
#   launch/viewer_screenshot.sh docs/viewer-overview.png launch/pa10_dnbc.toml 70 1280x720 265,40=docs/viewer-joint.png
#
# (at 1280x720 the tabs "overview", "joint 1", "joint 2", "joint 3" … sit at y 40, x about 45, 130, 195, 265, +70 each)
#
# Needs: neuromesh and nm-logger in ${CARGO_TARGET_DIR:-target}/release
# (cargo build --release -p neuromesh -p nm-logger), Debian's chromium
# (apt install chromium), and playwright-core for node (npm install
# playwright-core, in $PLAYWRIGHT_DIR, default /tmp/shot).
set -euo pipefail
cd "$(dirname "$0")/.."
shot="$(realpath -m "${1:-docs/viewer-overview.png}")"
launch="${2:-launch/pa10_dnbc.toml}"
wait_s="${3:-40}"
size="${4:-1280x720}"
shift $(( $# < 4 ? $# : 4 ))
clicks=""
for c in "$@"; do clicks+="${c%%=*}=$(realpath -m "${c#*=}");"; done
bin_dir="$(realpath -m "${CARGO_TARGET_DIR:-target}")/release"
bin="$bin_dir/neuromesh"
pw="${PLAYWRIGHT_DIR:-/tmp/shot}"
[ -x "$bin" ] && [ -x "$bin_dir/nm-logger" ] || { echo "build first: cargo build --release -p neuromesh -p nm-logger (no $bin_dir/{neuromesh,nm-logger})" >&2; exit 2; }
[ -x /usr/bin/chromium ] || { echo "no /usr/bin/chromium: apt install chromium" >&2; exit 2; }
[ -d "$pw/node_modules/playwright-core" ] || { echo "no playwright-core in $pw: (cd $pw && npm install playwright-core)" >&2; exit 2; }
[[ "$size" =~ ^[0-9]+x[0-9]+$ ]] || { echo "viewport size: WxH, e.g. 1280x720 (got $size)" >&2; exit 2; }
out="$(mktemp -d)"

"$bin" run "$launch" --out "$out" --clock realtime --duration $((wait_s + 30)) --quiet --serve > "$out/run.log" 2>&1 &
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
  const [width, height] = process.env.SIZE.split('x').map(Number);
  const page = await browser.newPage({ viewport: { width, height } });
  await page.goto(process.env.URL);
  await page.waitForTimeout(Number(process.env.WAIT_MS));
  await page.screenshot({ path: process.env.SHOT });
  console.log('screenshot: ' + process.env.SHOT);
  for (const c of process.env.CLICKS.split(';').filter(Boolean)) {
    const [xy, file] = [c.slice(0, c.indexOf('=')), c.slice(c.indexOf('=') + 1)];
    const [x, y] = xy.split(',').map(Number);
    await page.mouse.click(x, y);
    await page.waitForTimeout(8000);
    await page.screenshot({ path: file });
    console.log('screenshot: ' + file);
  }
  await browser.close();
})().catch(e => { console.error(e); process.exit(1); });
EOF
PW="$pw" URL="$url" SHOT="$shot" SIZE="$size" CLICKS="$clicks" WAIT_MS=$((wait_s * 1000)) node "$out/shot.js"
