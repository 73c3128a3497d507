// Opens the Rerun web viewer in headless Chromium and screenshots it once it
// shows the recording.
//
//   node shot.js URL OUT.png CHECK_CMD... 
//
// Every 2 s a screenshot goes to OUT.png and CHECK_CMD OUT.png runs (exit 0:
// the packing, periodic in its frame, and the series are on screen); stops
// once two consecutive checks pass with the same numbers (the viewer has
// taken in the whole recording: while it streams in, the plots grow and the
// time cursor follows), or fails after JAMREC_SHOT_SECS (default 120)
// seconds. Chromium is Debian's
// (CHROMIUM, default /usr/bin/chromium), driven by playwright-core.
'use strict';
const { chromium } = require('playwright-core');
const { spawnSync } = require('child_process');

const [url, out, ...check] = process.argv.slice(2);
const budgetMs = 1000 * Number(process.env.JAMREC_SHOT_SECS || 120);

(async () => {
  const browser = await chromium.launch({
    executablePath: process.env.CHROMIUM || '/usr/bin/chromium',
    headless: true,
    args: [
      '--no-sandbox', '--disable-gpu', '--use-angle=swiftshader', '--enable-unsafe-swiftshader',
      '--disable-background-networking', '--disable-component-update', '--disable-sync', '--no-first-run',
    ],
  });
  let ok = false;
  try {
    const page = await browser.newPage({ viewport: { width: 1600, height: 900 } });
    // The viewer's errors and warnings, less the known noise: GL performance
    // notes of the software rasterizer, and the welcome screen's fetches of
    // examples from the internet (unreachable here).
    const noise = /GL Driver Message|ERR_NAME_NOT_RESOLVED|Failed to fetch|Failed to load examples|RequestUserAttention/;
    page.on('console', (m) => {
      const text = m.text().split('\n')[0].slice(0, 200);
      if ((m.type() === 'error' || m.type() === 'warning') && !noise.test(text)) console.log(`viewer ${m.type()}: ${text}`);
    });
    page.on('pageerror', (e) => console.log(`page error: ${e.message}`));
    const start = Date.now();
    await page.goto(url, { waitUntil: 'load', timeout: budgetMs });
    let previous = null;
    while (Date.now() - start < budgetMs) {
      await page.waitForTimeout(2000);
      await page.screenshot({ path: out });
      const r = spawnSync(check[0], [...check.slice(1), out], { encoding: 'utf8' });
      const secs = ((Date.now() - start) / 1000).toFixed(1);
      const said = (r.stdout || '').trim();
      console.log(`${secs} s: ${said}${r.stderr ? ' ' + r.stderr.trim() : ''}`);
      if (r.status === 0 && said === previous) { ok = true; break; }
      previous = r.status === 0 ? said : null;
    }
  } finally {
    await browser.close();
  }
  process.exit(ok ? 0 : 1);
})().catch((e) => { console.error(e); process.exit(2); });
