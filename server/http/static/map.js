// The live map page of uwb-server, served from the binary at /map/ (README: "The live map").
// Plain JavaScript: no framework, no build step, nothing loaded from the internet. It reads the
// HTTP API with the user's bearer token and follows the push feed.
//
// Every string that comes from the server (tag, zone, gateway and device ids are chosen by
// users) reaches the page through textContent or setAttribute, never innerHTML.
'use strict';

(() => {
  const TRAIL_FIXES = 30;        // fixes kept per tag for its trail
  const STALE_MS = 10000;        // a tag without a fix this long is drawn faded
  const POLL_MS = 5000;          // zones, calibration, gateways, /metrics
  const ZONES_ONLY_POLLED_MS = 1000; // zones without the fence_events feed: a short visit shows
  const FEED_SILENCE_MS = 30000; // the server sends a keep-alive every 10 s: longer is a dead feed
  const TABLE_EVERY_MS = 250;    // the side tables are redrawn at most this often
  const TABLE_ROWS = 200;        // tags listed at most (the map shows them all)
  const TOKEN_KEY = 'uwb.map.token';
  const SVG_NS = 'http://www.w3.org/2000/svg';

  const QUALITY = {
    FIX_QUALITY_GOOD: ['q-good', 'good'],
    FIX_QUALITY_SUSPECT: ['q-suspect', 'suspect'],
    FIX_QUALITY_OUTSIDE_SITE: ['q-outside', 'outside site'],
  };
  const UNCHECKED = ['q-unspecified', 'unchecked'];

  const state = {
    token: '',
    anchors: new Map(), // id -> {x, y, z}
    unplacedAnchors: 0, // anchors without a surveyed position (not drawn)
    tags: new Map(),    // id -> {fix, trail: [{x, y}], seenMs}
    zones: new Map(),   // id -> {zone, occupants: Set of tag ids}
    plan: null,         // GET /api/v1/site when it has a floor plan, plus the image's object URL
    view: null,         // {minX, minY, maxX, maxY}, metres: what the map shows; grows as needed
    fit: null,          // {k, x0, y0}: SVG pixels per metre and the offsets
    tagEls: new Map(),  // id -> the SVG elements of one tag
    events: [],         // recent zone events, newest first
    fenceFeed: true,    // false once the server said it has no fence_events topic
    scrape: null,       // {ms, totals: Map gateway -> samples stored}
    rates: new Map(),   // gateway -> samples/s between the last two scrapes
    renderQueued: false,
    staticDirty: true,
    tableDue: 0,
  };

  // ---- DOM helpers: attributes by setAttribute, text by textContent (ids are user data) ----

  const $ = (id) => document.getElementById(id);

  function el(tag, attrs = {}, text) {
    const e = document.createElement(tag);
    for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
    if (text !== undefined) e.textContent = text;
    return e;
  }

  function svg(tag, attrs = {}, text) {
    const e = document.createElementNS(SVG_NS, tag);
    for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
    if (text !== undefined) e.textContent = text;
    return e;
  }

  function row(cells, attrs = {}) {
    const tr = el('tr', attrs);
    for (const c of cells) tr.append(c instanceof Node ? c : el('td', {}, String(c)));
    return tr;
  }

  const fmt = (v, digits) => (Number.isFinite(v) ? v.toFixed(digits) : '—');
  // int64 fields are JSON strings (protobuf's mapping); ms precision is plenty for display.
  const nsToMs = (ns) => Number(ns || 0) / 1e6;
  const clock = (ms) => (ms > 0 ? new Date(ms).toLocaleTimeString() : '—');

  function ago(ms) {
    if (!(ms > 0)) return 'never';
    const s = Math.max(0, (Date.now() - ms) / 1000);
    if (s < 1) return 'now';
    if (s < 120) return `${Math.round(s)} s ago`;
    if (s < 7200) return `${Math.round(s / 60)} min ago`;
    return `${Math.round(s / 3600)} h ago`;
  }

  // ---- errors: shown on the page, keyed so a cleared condition disappears ----

  const errors = new Map();

  function setError(key, message) {
    if (message) errors.set(key, message);
    else errors.delete(key);
    const box = $('errors');
    box.replaceChildren(...[...errors.values()].map((m) => el('div', { class: 'error' }, m)));
    box.hidden = errors.size === 0;
  }

  function setBadge(id, stateName, text) {
    const b = $(id);
    b.dataset.state = stateName;
    b.textContent = text;
  }

  // ---- the API ----

  class ApiError extends Error {
    constructor(status, code, message) {
      super(message);
      this.status = status;
      this.code = code;
    }
  }

  async function api(path, init = {}) {
    const headers = {};
    if (state.token) headers.Authorization = `Bearer ${state.token}`;
    let res;
    try {
      res = await fetch(path, { ...init, headers, cache: 'no-store' });
    } catch (e) {
      throw new ApiError(0, 'UNAVAILABLE', `${path}: the server cannot be reached (${e.message})`);
    }
    if (res.ok) return res;
    // The API's errors are {"code", "message"}; a proxy's may not be.
    let code = `HTTP ${res.status}`;
    let message = res.statusText;
    try {
      const body = await res.json();
      code = body.code || code;
      message = body.message || message;
    } catch (e) { /* not JSON: keep the status line */ }
    throw new ApiError(res.status, code, `${path}: ${code}: ${message}`);
  }

  const apiJson = async (path) => (await api(path)).json();

  // A 401 or 403 means the token is missing or lacks the role: say so and offer the login field.
  function checkAuth(err) {
    if (!(err instanceof ApiError) || (err.status !== 401 && err.status !== 403)) return false;
    const why = err.status === 401
      ? 'The server needs a token (401 UNAUTHENTICATED): open the page as /map/#token=YOUR_TOKEN or enter it above.'
      : 'This token may not read the API (403 PERMISSION_DENIED): use a viewer or operator token.';
    setError('auth', `${why} (${err.message})`);
    $('login').hidden = false;
    return true;
  }

  // Runs `load` now and every `ms` (a number, or a function giving it), its failure shown under
  // `key` until it succeeds again. A refused token stops it: asking again cannot succeed (a new
  // token reloads the page).
  function poll(key, ms, load) {
    const run = async () => {
      try {
        await load();
        setError(key, null);
      } catch (err) {
        if (checkAuth(err)) return;
        setError(key, err.message);
      }
      setTimeout(run, typeof ms === 'function' ? ms() : ms);
    };
    run();
  }

  // ---- the push feed: fetch() + a stream reader, because EventSource cannot send a token ----

  // Server-Sent Events framing as the HTML standard defines it, reduced to what uwb-server sends:
  // "field: value" lines build an event, a blank line dispatches it, ":" lines are comments.
  function sseParser(dispatch) {
    let buffer = '';
    let event = '';
    let data = [];
    return (chunk) => {
      buffer += chunk;
      const lines = buffer.split(/\r\n|\n|\r/);
      buffer = lines.pop(); // an unfinished line waits for the next chunk
      for (const line of lines) {
        if (line === '') {
          if (data.length) dispatch(event || 'message', data.join('\n'));
          event = '';
          data = [];
        } else if (!line.startsWith(':')) {
          const colon = line.indexOf(':');
          const field = colon < 0 ? line : line.slice(0, colon);
          let value = colon < 0 ? '' : line.slice(colon + 1);
          if (value.startsWith(' ')) value = value.slice(1);
          if (field === 'event') event = value;
          else if (field === 'data') data.push(value);
        }
      }
    };
  }

  // Reads one subscription until it ends; resolves when the server closes it, rejects on errors.
  async function readFeed(topic, handlers) {
    const abort = new AbortController();
    let watchdog = 0;
    const alive = () => {
      clearTimeout(watchdog);
      watchdog = setTimeout(() => abort.abort(), FEED_SILENCE_MS);
    };
    alive();
    try {
      const res = await api(`/api/v1/feed?topic=${encodeURIComponent(topic)}`, { signal: abort.signal });
      const reader = res.body.pipeThrough(new TextDecoderStream()).getReader();
      const parse = sseParser((event, data) => {
        const msg = JSON.parse(data);
        if (event === 'subscribed') handlers.subscribed(msg);
        else if (event === 'message') handlers.message(msg.payload || []);
        else if (event === 'skipped') handlers.skipped(msg.skipped);
      });
      for (;;) {
        const { value, done } = await reader.read();
        if (done) return;
        alive();
        parse(value);
      }
    } catch (err) {
      if (abort.signal.aborted) throw new Error(`nothing received for ${FEED_SILENCE_MS / 1000} s`);
      throw err;
    } finally {
      clearTimeout(watchdog);
    }
  }

  // Follows a topic for good: reconnects with exponential backoff (1 s doubling to 30 s, with
  // jitter so many browsers do not return at once). Stops on 401/403 (a new token reloads the
  // page) and, for fence_events, on 400 from a server without that topic (zones are then polled).
  async function follow(topic, badge, label, onItems) {
    let failures = 0;
    let skipped = 0;
    for (;;) {
      setBadge(badge, 'connecting', `${label}: connecting`);
      let why;
      try {
        await readFeed(topic, {
          subscribed: () => {
            failures = 0;
            setBadge(badge, 'live', `${label}: live`);
            setError(`feed-${topic}`, null);
          },
          message: onItems,
          skipped: (n) => {
            // This tab read too slowly and the server dropped items for it: tell the user.
            skipped += n;
            setBadge(badge, 'live', `${label}: live (${skipped} skipped)`);
          },
        });
        why = 'the server ended the feed';
      } catch (err) {
        if (checkAuth(err)) {
          setBadge(badge, 'error', `${label}: refused`);
          return;
        }
        if (err instanceof ApiError && err.status === 400 && topic !== 'location_updates') {
          setBadge(badge, 'off', `${label}: polled`);
          return 'unsupported';
        }
        why = err.message;
      }
      failures += 1;
      const delay = Math.min(30000, 1000 * 2 ** Math.min(failures - 1, 5)) * (0.75 + Math.random() * 0.5);
      setBadge(badge, 'down', `${label}: reconnecting`);
      setError(`feed-${topic}`, `The live feed (${topic}) dropped: ${why}. Reconnecting in ${Math.round(delay / 1000)} s.`);
      await new Promise((r) => setTimeout(r, delay));
    }
  }

  // ---- data into state ----

  const pointOf = (p) => ({ x: (p && p.x_m) || 0, y: (p && p.y_m) || 0, z: (p && p.z_m) || 0 });

  // Only fixes that passed the checks (or were not checked) widen the map: one wild fix far
  // outside the site must not shrink everything else to a dot.
  const trusted = (fix) => !fix.quality || fix.quality === 'FIX_QUALITY_GOOD' || fix.quality === 'FIX_QUALITY_UNSPECIFIED';

  function takeFixes(fixes) {
    const now = Date.now();
    for (const fix of fixes) {
      if (!fix.tag_id) continue;
      let tag = state.tags.get(fix.tag_id);
      if (!tag) {
        tag = { trail: [] };
        state.tags.set(fix.tag_id, tag);
      }
      // With the server's tracking filter on, the tag is drawn at its filtered estimate.
      const p = pointOf(fix.tracked ? fix.tracked.position : fix.position);
      tag.fix = fix;
      tag.seenMs = now;
      tag.trail.push(p);
      if (tag.trail.length > TRAIL_FIXES) tag.trail.shift();
      if (trusted(fix)) includeInView([p]);
    }
    scheduleRender();
  }

  function takeZoneEvents(events) {
    for (const e of events) {
      const zone = state.zones.get(e.zone_id);
      if (zone) {
        if (e.kind === 'ZONE_EVENT_KIND_ENTER') zone.occupants.add(e.tag_id);
        if (e.kind === 'ZONE_EVENT_KIND_EXIT') zone.occupants.delete(e.tag_id);
      }
      state.events.unshift(e);
    }
    state.events.length = Math.min(state.events.length, 20);
    state.staticDirty = true;
    scheduleRender();
  }

  async function loadDevices() {
    const { devices = [] } = await apiJson('/api/v1/devices?role=anchor');
    state.anchors.clear();
    state.unplacedAnchors = 0;
    for (const d of devices) {
      if (d.position) state.anchors.set(d.id, pointOf(d.position));
      else state.unplacedAnchors += 1;
    }
    includeInView([...state.anchors.values()]);
    state.staticDirty = true;
    scheduleRender();
  }

  async function loadZones() {
    // The server answers a page of zones at a time; follow next_page_token to the last.
    const zones = [];
    let token = '';
    do {
      const page = await apiJson('/api/v1/zones' + (token ? '?page_token=' + encodeURIComponent(token) : ''));
      zones.push(...(page.zones || []));
      token = page.next_page_token || '';
    } while (token);
    state.zones = new Map(zones.map((z) => [z.id, { zone: z, occupants: new Set(z.occupant_tag_ids || []) }]));
    includeInView(zones.flatMap((z) => (z.polygon || []).map((v) => ({ x: v.x_m || 0, y: v.y_m || 0 }))));
    state.staticDirty = true;
    scheduleRender();
  }

  async function loadSite() {
    const site = await apiJson('/api/v1/site');
    if (!site.floor_plan) return;
    const blob = await (await api(site.url)).blob();
    const url = URL.createObjectURL(blob);
    let { width_px: w, height_px: h } = site;
    if (!(w > 0 && h > 0)) {
      // The file did not state its size (an SVG without one): the browser measures it.
      const img = new Image();
      img.src = url;
      await img.decode();
      w = img.naturalWidth;
      h = img.naturalHeight;
    }
    state.plan = { ...site, width_px: w, height_px: h, objectUrl: url };
    const s = site.scale_m_per_px;
    // The image's top-left corner is the origin; site y grows up, image rows down.
    includeInView([
      { x: site.origin_x_m, y: site.origin_y_m },
      { x: site.origin_x_m + w * s, y: site.origin_y_m - h * s },
    ]);
    state.staticDirty = true;
    scheduleRender();
  }

  async function loadCalibration() {
    const { jobs = [] } = await apiJson('/api/v1/calibration/jobs?limit=20');
    let active = jobs.find((j) => j.active);
    if (!active && jobs.length === 20) {
      // The active job may be older than the 20 newest: the device config names it.
      try {
        const config = await apiJson('/api/v1/calibration/device-config');
        active = await apiJson(`/api/v1/calibration/jobs/${encodeURIComponent(config.job_id)}`);
      } catch (err) {
        if (!(err instanceof ApiError) || err.status !== 400) throw err; // 400: none active
      }
    }
    await renderCalibration(active, jobs.filter((j) => j.status === 'JOB_STATUS_RUNNING' || j.status === 'JOB_STATUS_QUEUED'));
  }

  async function loadGateways() {
    const { gateways = [] } = await apiJson('/api/v1/gateways');
    let rateNote = '';
    try {
      await scrapeRates();
    } catch (err) {
      rateNote = err.message; // the table still shows when each gateway was last seen
    }
    renderGateways(gateways, rateNote);
  }

  // Samples/s per gateway: the change of uwb_ingest_samples_total{gateway} between two scrapes.
  async function scrapeRates() {
    const text = await (await api('/metrics')).text();
    const totals = new Map();
    const re = /^uwb_ingest_samples_total\{gateway="((?:[^"\\]|\\.)*)"\} (\S+)$/gm;
    for (const m of text.matchAll(re)) {
      const id = m[1].replace(/\\(.)/g, (_, c) => (c === 'n' ? '\n' : c));
      totals.set(id, Number(m[2]));
    }
    const now = Date.now();
    if (state.scrape) {
      const dt = (now - state.scrape.ms) / 1000;
      for (const [id, total] of totals) {
        const before = state.scrape.totals.get(id) ?? 0;
        state.rates.set(id, Math.max(0, (total - before) / dt));
      }
    }
    state.scrape = { ms: now, totals };
  }

  // ---- the map's geometry: site metres (y up) to SVG pixels (y down) ----

  function includeInView(points) {
    let v = state.view;
    let grew = false;
    for (const p of points) {
      if (!Number.isFinite(p.x) || !Number.isFinite(p.y)) continue;
      if (!v) {
        v = { minX: p.x, maxX: p.x, minY: p.y, maxY: p.y };
        grew = true;
      } else if (p.x < v.minX || p.x > v.maxX || p.y < v.minY || p.y > v.maxY) {
        // Grow with a margin so a tag walking along the edge does not refit on every fix.
        v = {
          minX: Math.min(v.minX, p.x - 1), maxX: Math.max(v.maxX, p.x + 1),
          minY: Math.min(v.minY, p.y - 1), maxY: Math.max(v.maxY, p.y + 1),
        };
        grew = true;
      }
    }
    if (grew) {
      state.view = v;
      state.staticDirty = true;
    }
  }

  // The Fit button: everything known now, so the view may also shrink.
  function refit() {
    state.view = null;
    includeInView([...state.anchors.values()]);
    for (const z of state.zones.values()) includeInView((z.zone.polygon || []).map((v) => ({ x: v.x_m || 0, y: v.y_m || 0 })));
    for (const t of state.tags.values()) if (trusted(t.fix)) includeInView(t.trail.slice(-1));
    if (state.plan) {
      const p = state.plan;
      includeInView([{ x: p.origin_x_m, y: p.origin_y_m },
        { x: p.origin_x_m + p.width_px * p.scale_m_per_px, y: p.origin_y_m - p.height_px * p.scale_m_per_px }]);
    }
    state.staticDirty = true;
    scheduleRender();
  }

  function computeFit() {
    const box = $('map').getBoundingClientRect();
    const pad = 36;
    const v = state.view || { minX: 0, maxX: 10, minY: 0, maxY: 10 };
    const dx = Math.max(v.maxX - v.minX, 1);
    const dy = Math.max(v.maxY - v.minY, 1);
    const k = Math.max(1e-6, Math.min((box.width - 2 * pad) / dx, (box.height - 2 * pad) / dy));
    return {
      k,
      x0: pad + (box.width - 2 * pad - dx * k) / 2 - v.minX * k,
      y0: pad + (box.height - 2 * pad - dy * k) / 2 + (v.minY + dy) * k,
      width: box.width,
      height: box.height,
    };
  }

  const sx = (x) => state.fit.x0 + x * state.fit.k;
  const sy = (y) => state.fit.y0 - y * state.fit.k;

  // 1, 2 or 5 times a power of ten, at least `min`.
  function niceStep(min) {
    const p = 10 ** Math.floor(Math.log10(min));
    return [1, 2, 5, 10].map((m) => m * p).find((s) => s >= min);
  }

  // ---- drawing ----

  function scheduleRender() {
    if (state.renderQueued) return;
    state.renderQueued = true;
    requestAnimationFrame(() => {
      state.renderQueued = false;
      if (state.staticDirty) {
        state.staticDirty = false;
        state.fit = computeFit();
        drawStatic();
      }
      drawTags();
      if (Date.now() >= state.tableDue) {
        state.tableDue = Date.now() + TABLE_EVERY_MS;
        renderTagTable();
        renderZoneTable();
      }
    });
  }

  function drawStatic() {
    drawPlan();
    drawGrid();
    drawZones();
    drawAnchors();
    drawScale();
  }

  function drawPlan() {
    const layer = $('layer-plan');
    layer.replaceChildren();
    const p = state.plan;
    if (!p) return;
    const k = state.fit.k * p.scale_m_per_px;
    layer.append(svg('image', {
      href: p.objectUrl, x: sx(p.origin_x_m), y: sy(p.origin_y_m),
      width: p.width_px * k, height: p.height_px * k, preserveAspectRatio: 'none', class: 'plan',
    }));
  }

  function drawGrid() {
    const layer = $('layer-grid');
    layer.replaceChildren();
    const { k, width, height } = state.fit;
    const step = niceStep(48 / k); // grid lines at least 48 px apart
    const x1 = (0 - state.fit.x0) / k;
    const x2 = (width - state.fit.x0) / k;
    const y1 = (state.fit.y0 - height) / k;
    const y2 = state.fit.y0 / k;
    for (let x = Math.ceil(x1 / step) * step; x <= x2; x += step) {
      layer.append(svg('line', { x1: sx(x), x2: sx(x), y1: 0, y2: height, class: x === 0 ? 'axis' : 'grid' }));
      layer.append(svg('text', { x: sx(x) + 3, y: height - 4, class: 'grid-label' }, `${+x.toFixed(6)} m`));
    }
    for (let y = Math.ceil(y1 / step) * step; y <= y2; y += step) {
      layer.append(svg('line', { x1: 0, x2: width, y1: sy(y), y2: sy(y), class: y === 0 ? 'axis' : 'grid' }));
      layer.append(svg('text', { x: 3, y: sy(y) - 3, class: 'grid-label' }, `${+y.toFixed(6)} m`));
    }
  }

  function drawScale() {
    const layer = $('layer-scale');
    layer.replaceChildren();
    const metres = niceStep(100 / state.fit.k);
    const len = metres * state.fit.k;
    // Bottom right, above the grid's x labels (the legend is top right).
    const x = state.fit.width - len - 24;
    const y = state.fit.height - 22;
    layer.append(svg('rect', { x: x - 6, y: y - 18, width: len + 12, height: 26, class: 'scale-bg' }));
    layer.append(svg('path', { d: `M${x},${y - 5}V${y}H${x + len}V${y - 5}`, class: 'scale-bar' }));
    layer.append(svg('text', { x: x + len / 2, y: y - 7, class: 'scale-label' }, `${metres} m`));
  }

  function drawZones() {
    const layer = $('layer-zones');
    layer.replaceChildren();
    for (const [id, { zone, occupants }] of state.zones) {
      const vertices = zone.polygon || [];
      if (vertices.length < 3) continue;
      const g = svg('g', { class: occupants.size ? 'zone occupied' : 'zone', 'data-zone-id': id, 'data-occupants': occupants.size });
      g.append(svg('polygon', { points: vertices.map((v) => `${sx(v.x_m || 0)},${sy(v.y_m || 0)}`).join(' ') }));
      // Label at the vertices' mean: inside for the convex zones most sites draw.
      const cx = vertices.reduce((a, v) => a + (v.x_m || 0), 0) / vertices.length;
      const cy = vertices.reduce((a, v) => a + (v.y_m || 0), 0) / vertices.length;
      g.append(svg('text', { x: sx(cx), y: sy(cy), class: 'zone-label' }, `${id} · ${occupants.size}`));
      const band = zone.z_min_m !== undefined ? `, height ${zone.z_min_m}–${zone.z_max_m} m` : '';
      g.append(svg('title', {}, `zone ${id}${band}: ${occupants.size} inside${occupants.size ? ` (${[...occupants].join(', ')})` : ''}`));
      layer.append(g);
    }
  }

  function drawAnchors() {
    const layer = $('layer-anchors');
    layer.replaceChildren();
    for (const [id, p] of state.anchors) {
      const x = sx(p.x);
      const y = sy(p.y);
      const g = svg('g', { class: 'anchor', 'data-anchor-id': id, 'data-x': p.x, 'data-y': p.y });
      g.append(svg('path', { d: `M${x},${y - 8}L${x + 7},${y + 5}L${x - 7},${y + 5}Z` }));
      g.append(svg('text', { x: x + 9, y: y + 4, class: 'anchor-label' }, id));
      g.append(svg('title', {}, `anchor ${id} at (${fmt(p.x, 2)}, ${fmt(p.y, 2)}, ${fmt(p.z, 2)}) m`));
      layer.append(g);
    }
  }

  // One tag's elements, made once and then only moved: a frame with a thousand tags must be cheap.
  function tagElements(id) {
    let e = state.tagEls.get(id);
    if (e) return e;
    e = {
      trail: svg('polyline', { class: 'trail', 'data-tag-id': id }),
      g: svg('g', { class: 'tag', 'data-tag-id': id }),
      ring: svg('circle', { class: 'ring' }),
      dot: svg('circle', { r: 6 }),
      label: svg('text', { class: 'tag-label' }, id),
      title: svg('title'),
    };
    e.g.append(e.ring, e.dot, e.label, e.title);
    $('layer-trails').append(e.trail);
    $('layer-tags').append(e.g);
    state.tagEls.set(id, e);
    return e;
  }

  function describeFix(id, fix) {
    const [, quality] = QUALITY[fix.quality] || UNCHECKED;
    const p = pointOf(fix.position);
    const lines = [
      `tag ${id}: ${quality}`,
      `at (${fmt(p.x, 2)}, ${fmt(p.y, 2)}, ${fmt(p.z, 2)}) m, ±${fmt(fix.horizontal_sigma_m, 3)} m (1σ)`,
      `residual RMS ${fmt(fix.residual_rms_m, 3)} m, DOP ${fmt(fix.dop, 2)}, ${fix.anchors_used} anchors`,
      `fix time ${clock(nsToMs(fix.time_ns))}, calibration ${fix.calibration_job_id === '0' ? 'none' : `job ${fix.calibration_job_id}`}`,
    ];
    if (fix.tracked) {
      const t = fix.tracked;
      const q = pointOf(t.position);
      const speed = Math.hypot(t.vx_mps || 0, t.vy_mps || 0, t.vz_mps || 0);
      lines.push(`filtered (${fmt(q.x, 2)}, ${fmt(q.y, 2)}, ${fmt(q.z, 2)}) m, ±${fmt(t.horizontal_sigma_m, 3)} m, ` +
        `${fmt(speed, 2)} m/s (drawn)`);
    }
    if ((fix.excluded_anchor_ids || []).length) lines.push(`excluded: ${fix.excluded_anchor_ids.join(', ')}`);
    for (const r of fix.quality_reasons || []) lines.push(r);
    return lines.join('\n');
  }

  function drawTags() {
    const now = Date.now();
    const k = state.fit.k;
    for (const [id, tag] of state.tags) {
      const e = tagElements(id);
      const p = tag.trail[tag.trail.length - 1];
      const x = sx(p.x);
      const y = sy(p.y);
      const [cls] = QUALITY[tag.fix.quality] || UNCHECKED;
      e.g.setAttribute('class', `tag ${cls}${now - tag.seenMs > STALE_MS ? ' stale' : ''}`);
      e.g.setAttribute('data-x', p.x);
      e.g.setAttribute('data-y', p.y);
      e.g.setAttribute('data-quality', tag.fix.quality || 'FIX_QUALITY_UNSPECIFIED');
      e.dot.setAttribute('cx', x);
      e.dot.setAttribute('cy', y);
      e.ring.setAttribute('cx', x);
      e.ring.setAttribute('cy', y);
      const sigma = tag.fix.tracked ? tag.fix.tracked.horizontal_sigma_m : tag.fix.horizontal_sigma_m;
      e.ring.setAttribute('r', Math.max(0, (sigma || 0) * k));
      e.label.setAttribute('x', x + 9);
      e.label.setAttribute('y', y - 8);
      e.title.textContent = describeFix(id, tag.fix);
      e.trail.setAttribute('points', tag.trail.map((q) => `${sx(q.x)},${sy(q.y)}`).join(' '));
    }
  }

  // ---- side panels ----

  function renderTagTable() {
    const ids = [...state.tags.keys()].sort();
    $('tag-count').textContent = ids.length;
    const rows = ids.slice(0, TABLE_ROWS).map((id) => {
      const { fix, seenMs } = state.tags.get(id);
      const [cls, quality] = QUALITY[fix.quality] || UNCHECKED;
      const q = el('td', { class: cls, title: (fix.quality_reasons || []).join('\n') }, quality);
      return row([id, q, fmt(fix.horizontal_sigma_m, 3), fmt(fix.residual_rms_m, 3), fix.anchors_used ?? '—', ago(seenMs)],
        { 'data-tag-id': id });
    });
    if (ids.length > TABLE_ROWS) rows.push(row([`… ${ids.length - TABLE_ROWS} more on the map`, '', '', '', '', '']));
    $('tags-table').tBodies[0].replaceChildren(...rows);
  }

  function renderZoneTable() {
    $('zone-count').textContent = state.zones.size;
    const rows = [...state.zones].map(([id, { occupants }]) => {
      const names = [...occupants].sort();
      const shown = names.slice(0, 8).join(', ') + (names.length > 8 ? ` … +${names.length - 8}` : '');
      return row([id, el('td', { class: 'zone-count', 'data-zone-id': id }, String(occupants.size)), shown || '—'],
        { 'data-zone-id': id });
    });
    if (!rows.length) rows.push(row(['no zones (uwbctl zones add)', '', '']));
    $('zones-table').tBodies[0].replaceChildren(...rows);
    $('zone-events').replaceChildren(...state.events.map((e) => el('li', {},
      `${clock(nsToMs(e.time_ns))} ${e.tag_id} ${e.kind === 'ZONE_EVENT_KIND_ENTER' ? 'entered' : 'left'} ${e.zone_id}`)));
  }

  const reportCache = new Map(); // job id -> its report (a finished job's report never changes)

  async function reportOf(job) {
    if (job.report && (job.report.devices || []).length) return job.report;
    if (!reportCache.has(job.job_id)) {
      reportCache.set(job.job_id, await apiJson(`/api/v1/calibration/jobs/${encodeURIComponent(job.job_id)}/report`));
    }
    return reportCache.get(job.job_id);
  }

  // The enum's word, as uwbctl prints it: CALIBRATION_METHOD_BEST -> best.
  const methodWord = (m) => String(m || '').replace('CALIBRATION_METHOD_', '').toLowerCase();

  async function renderCalibration(active, running) {
    const summary = $('calibration-summary');
    if (active) {
      const verdict = (active.verdict || '').replace('CALIBRATION_VERDICT_', '').toLowerCase();
      summary.textContent = `Active: job ${active.job_id} (${methodWord(active.method)}), verdict ${verdict || '—'}, finished ${clock(nsToMs(active.finished_ns))}`;
      summary.dataset.activeJob = active.job_id;
    } else {
      summary.textContent = 'No calibration active: fixes use the DecaWave default delays.';
      delete summary.dataset.activeJob;
    }
    $('calibration-running').replaceChildren(...running.map((j) => {
      const d = el('div', { class: 'job', 'data-job-id': j.job_id });
      const status = j.status === 'JOB_STATUS_RUNNING' ? 'running' : 'queued';
      d.append(el('span', {}, `job ${j.job_id} (${methodWord(j.method)}) ${status} ${fmt(j.progress_percent, 0)} %`),
        el('progress', { max: 100, value: j.progress_percent || 0 }));
      return d;
    }));
    const rows = [];
    if (active) {
      const report = await reportOf(active);
      for (const d of report.devices || []) {
        rows.push(row([d.id, fmt(d.delay_ticks, 1), d.stderr_ticks === undefined ? '—' : fmt(d.stderr_ticks, 2), d.tx_antenna_delay_ticks],
          { 'data-device-id': d.id }));
      }
    }
    $('delays-table').tBodies[0].replaceChildren(...rows);
  }

  function renderGateways(gateways, rateNote) {
    $('gateway-count').textContent = gateways.length;
    const rows = gateways.map((g) => {
      const rate = state.rates.get(g.id);
      const seen = nsToMs(g.last_seen_ns);
      const r = el('td', { class: 'rate', title: rateNote }, rate === undefined ? (rateNote ? 'n/a' : '…') : fmt(rate, 1));
      return row([el('td', { title: g.description || '' }, g.id), el('td', { title: clock(seen) }, ago(seen)), r],
        { 'data-gateway-id': g.id });
    });
    if (!rows.length) rows.push(row(['no gateway has sent data yet', '', '']));
    $('gateways-table').tBodies[0].replaceChildren(...rows);
  }

  // ---- start ----

  // The token: from the URL fragment (#token=..., which browsers never send to a server), else
  // the one this tab kept. The fragment is removed at once so it does not linger in history.
  function takeToken() {
    const fragment = new URLSearchParams(location.hash.slice(1));
    if (fragment.has('token')) {
      sessionStorage.setItem(TOKEN_KEY, fragment.get('token'));
      history.replaceState(null, '', location.pathname + location.search);
    }
    state.token = sessionStorage.getItem(TOKEN_KEY) || '';
  }

  function wireControls() {
    $('login').addEventListener('submit', (ev) => {
      ev.preventDefault();
      sessionStorage.setItem(TOKEN_KEY, $('token-input').value.trim());
      location.reload(); // every request and feed starts again with the new token
    });
    $('forget').addEventListener('click', () => {
      sessionStorage.removeItem(TOKEN_KEY);
      location.reload();
    });
    $('fit').addEventListener('click', refit);
    new ResizeObserver(() => {
      state.staticDirty = true;
      scheduleRender();
    }).observe($('map'));
    // Ages in the tables and faded stale tags advance without new data too.
    setInterval(() => {
      state.tableDue = 0;
      scheduleRender();
    }, 1000);
  }

  async function start() {
    takeToken();
    wireControls();
    if (!state.token) $('login').hidden = false;
    try {
      await loadSite();
      setError('site', null);
    } catch (err) {
      if (!checkAuth(err)) setError('site', `Floor plan: ${err.message}`);
    }
    poll('devices', POLL_MS * 6, loadDevices);
    try {
      takeFixes((await apiJson('/api/v1/positions')).positions || []);
    } catch (err) {
      if (!checkAuth(err)) setError('positions', err.message);
    }
    follow('location_updates', 'feed-status', 'positions', takeFixes);
    // Zones are polled too: occupancy from the server corrects anything a dropped feed missed,
    // and more often from a server without zone events.
    poll('zones', () => (state.fenceFeed ? POLL_MS : ZONES_ONLY_POLLED_MS), loadZones);
    follow('fence_events', 'fence-status', 'zones', takeZoneEvents).then((end) => {
      if (end === 'unsupported') state.fenceFeed = false;
    });
    poll('calibration', POLL_MS, loadCalibration);
    poll('gateways', POLL_MS, loadGateways);
  }

  start();
})();
