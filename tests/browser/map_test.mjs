// Drives the live map page in headless Chromium (Debian's, through playwright-core) against a
// running uwb-server that run.sh set up, and checks what a user would see: no console or page
// errors, the anchors and the tags drawn, tags moving between two moments, a zone's occupancy
// counter changing, the calibration and gateway panels filled. Screenshots in UWB_ARTIFACTS.
import { spawn } from 'node:child_process';
import { chromium } from 'playwright-core';

const env = (name) => {
  const v = process.env[name];
  if (!v) throw new Error(`map_test.mjs: ${name} is not set (run it through tests/browser/run.sh)`);
  return v;
};
const base = env('UWB_MAP_URL');
const artifacts = env('UWB_ARTIFACTS');
const anchors = Number(env('UWB_ANCHORS'));
const tags = Number(env('UWB_TAGS'));
const zone = env('UWB_ZONE');
const gateway = env('UWB_GATEWAY');

const started = Date.now();
const failures = [];
const problems = []; // console errors and page errors, collected throughout
const log = (m) => console.log(`browser test [${((Date.now() - started) / 1000).toFixed(1)} s] ${m}`);

// Checks `probe` (run in the page) until it returns a truthy value or `ms` pass.
async function waitFor(page, what, ms, probe, arg) {
  try {
    const handle = await page.waitForFunction(probe, arg, { timeout: ms, polling: 200 });
    const value = await handle.jsonValue();
    log(`ok: ${what}`);
    return value;
  } catch (e) {
    failures.push(`${what}: not seen within ${ms / 1000} s`);
    log(`FAILED: ${what}`);
    return null;
  }
}

const tagPositions = (page) => page.$$eval('#layer-tags g.tag', (gs) =>
  Object.fromEntries(gs.map((g) => [g.dataset.tagId, [Number(g.dataset.x), Number(g.dataset.y)]])));

const browser = await chromium.launch({ executablePath: env('UWB_CHROMIUM'), headless: true });
let stream = null;
try {
  const page = await browser.newPage({ viewport: { width: 1440, height: 900 } });
  page.on('console', (m) => { if (m.type() === 'error') problems.push(`console error: ${m.text()}`); });
  page.on('pageerror', (e) => problems.push(`page error: ${e.message}`));

  // The token in the fragment: the page keeps it in sessionStorage and drops it from the URL.
  await page.goto(`${base}/map/#token=${env('UWB_VIEWER_TOKEN')}`);
  if ((await page.evaluate(() => location.hash)) !== '') failures.push('the token stayed in the URL fragment');

  await waitFor(page, `the ${anchors} anchors drawn`, 10000,
    (n) => document.querySelectorAll('#layer-anchors g.anchor').length === n, anchors);
  await waitFor(page, 'the floor plan drawn', 10000, () => !!document.querySelector('#layer-plan image'));
  await waitFor(page, 'the position feed live', 10000,
    () => document.getElementById('feed-status').dataset.state === 'live');

  // Now the tags start walking (run.sh's stream.sh: uwb-sim's live gateway, 40 s at most).
  stream = spawn('bash', [env('UWB_STREAM')], { stdio: 'inherit' });
  stream.on('exit', (code, signal) => {
    if (code) failures.push(`the simulated gateway failed (exit ${code}); see sim.log`);
    else if (!signal) log('the simulated gateway finished');
  });
  log('the simulated gateway streams');
  await waitFor(page, `the ${tags} tags drawn`, 15000,
    (n) => document.querySelectorAll('#layer-tags g.tag').length === n, tags);
  await page.screenshot({ path: `${artifacts}/map-first.png` });

  // Two moments 1.5 s apart: the simulated tags walk at 1 m/s.
  const before = await tagPositions(page);
  await page.waitForTimeout(1500);
  const after = await tagPositions(page);
  const moved = Object.keys(after).filter((id) => before[id] &&
    Math.hypot(after[id][0] - before[id][0], after[id][1] - before[id][1]) > 0.3);
  if (moved.length === 0) failures.push(`no tag moved more than 0.3 m in 1.5 s: ${JSON.stringify({ before, after })}`);
  else log(`ok: tags moved: ${moved.join(', ')}`);
  // run.sh starts the server with --tracking-filter: each tag is drawn at its filtered estimate.
  const filtered = await page.evaluate(() => [...document.querySelectorAll('#layer-tags g.tag title')]
    .filter((t) => t.textContent.includes('filtered (')).length);
  if (filtered !== tags) failures.push(`${filtered} of ${tags} tags show their filtered estimate`);
  else log(`ok: every tag drawn at its tracking filter's estimate`);

  const counter = `td.zone-count[data-zone-id="${zone}"]`;
  const first = await waitFor(page, `zone ${zone} listed with a counter`, 10000,
    (sel) => document.querySelector(sel)?.textContent, counter);
  if (first !== null) {
    log(`zone ${zone}: ${first} inside at first`);
    await waitFor(page, `zone ${zone}'s occupancy counter changing from ${first}`, 20000,
      ([sel, was]) => { const t = document.querySelector(sel)?.textContent; return t !== undefined && t !== was && t; },
      [counter, first]);
    await page.screenshot({ path: `${artifacts}/map-zone.png` });
  }

  await waitFor(page, 'the active calibration (its method by name) and its delays with standard errors', 10000, () => {
    const summary = document.getElementById('calibration-summary');
    const rows = [...document.querySelectorAll('#delays-table tbody tr')];
    return summary.dataset.activeJob && summary.textContent.includes('(paper)') && rows.length > 0 &&
      rows.every((r) => /^\d+\.\d+$/.test(r.cells[2].textContent));
  });
  await waitFor(page, `gateway ${gateway} with its last-seen time and a sample rate`, 15000, (id) => {
    const r = document.querySelector(`#gateways-table tr[data-gateway-id="${id}"]`);
    return r && /ago|now/.test(r.cells[1].textContent) && Number(r.cells[2].textContent) > 0;
  }, gateway);
  await waitFor(page, 'fix quality and uncertainty in the tag table', 5000, () =>
    [...document.querySelectorAll('#tags-table tbody tr')].some((r) => r.cells[1].textContent === 'good' &&
      Number(r.cells[2].textContent) > 0));

  const banner = await page.$$eval('#errors .error', (es) => es.map((e) => e.textContent));
  for (const b of banner) failures.push(`the page shows an error: ${b}`);
  await page.screenshot({ path: `${artifacts}/map.png` });

  // A wrong token: the refusal is on the page (not only in the console) with the token field.
  // The browser logs each 401 as a console error here, as it should: not counted as problems.
  const refused = await browser.newPage({ viewport: { width: 1200, height: 700 } });
  refused.on('pageerror', (e) => problems.push(`page error (wrong token): ${e.message}`));
  await refused.goto(`${base}/map/#token=not-a-token-of-this-server`);
  await waitFor(refused, 'a wrong token shown as a 401 error with the token field', 10000, () =>
    [...document.querySelectorAll('#errors .error')].some((e) => e.textContent.includes('401')) &&
    !document.getElementById('login').hidden &&
    document.getElementById('feed-status').dataset.state === 'error');
  await refused.screenshot({ path: `${artifacts}/map-wrong-token.png` });
  await refused.close();

  // The server stops: the dropped feed is shown on the page, with the reconnect it tries.
  const stopping = problems.length;
  process.kill(Number(env('UWB_SERVER_PID')), 'SIGTERM');
  await waitFor(page, 'a dropped feed shown on the page, reconnecting', 15000, () =>
    document.getElementById('feed-status').dataset.state !== 'live' &&
    [...document.querySelectorAll('#errors .error')].some((e) => /live feed \(location_updates\) dropped.*Reconnecting in/.test(e.textContent)));
  await page.screenshot({ path: `${artifacts}/map-feed-dropped.png` });
  problems.length = stopping; // the failed reconnects are console errors, as they should be
} finally {
  if (stream && stream.exitCode === null) stream.kill('SIGTERM');
  await browser.close();
}

failures.push(...problems);
if (failures.length) {
  console.error(`browser test FAILED (${failures.length}):\n  ${failures.join('\n  ')}`);
  console.error(`screenshots and logs in ${artifacts}`);
  process.exit(1);
}
log(`passed; screenshots in ${artifacts}`);
