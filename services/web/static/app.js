// The LMT console's page: reads /api/info, /api/catalogue, /api/events, /api/sky and the live
// stream /api/stream (Server-Sent Events), sends commands with POST /api/commands.
'use strict';

const $ = (id) => document.getElementById(id);
const state = {
  info: null, mount: null, token: sessionStorage.getItem('lmt-token') || '',
  catalogue: [], last: null, skyTarget: undefined, sky: null,
  err: [[], [], []], tau: [[], [], []],
};
const WINDOW_S = 60;
const fmt = (x, d) => (x === null || x === undefined || !isFinite(x)) ? '–' : Number(x).toFixed(d);
const wrap360 = (a) => ((a % 360) + 360) % 360;

function setText(id, text, cls) {
  const el = $(id);
  el.textContent = text;
  if (cls !== undefined) el.className = cls;
}

async function getJson(url) {
  const r = await fetch(url);
  const j = await r.json();
  if (!r.ok) throw new Error(j.error || ('HTTP ' + r.status));
  return j;
}

// ---- access -------------------------------------------------------------------------------
// Alarms muted on this page (their flashing stops; they stay listed): "source code" -> until (ms).
const MUTE_MS = 10 * 60 * 1000;
const muted = new Map();

// The mount's alarm list (AlarmState, from ControllerStatus's stream: status.alarms): ack sends
// ack_alarm (the axis controller records who); mute is this page's only.
function showAlarms(list) {
  const body = $('alarms').tBodies[0];
  const now = Date.now();
  const rows = [];
  for (const a of list || []) {
    const key = a.source + ' ' + a.code;
    const muteKey = state.mount + ' ' + key;  // per mount: lmt2's alarm of the same code is not muted with lmt1's
    const isMuted = (muted.get(muteKey) || 0) > now;
    const tr = document.createElement('tr');
    tr.className = a.severity + ' ' + a.state + (a.acknowledged ? ' acked' : ' unacked') + (isMuted ? ' muted' : '');
    tr.dataset.key = key;
    const cells = [a.raised_utc, a.severity, a.source, a.code, a.state,
      a.acknowledged ? 'by ' + a.acknowledged_by : 'no', String(a.count),
      a.text + (a.cleared_by && a.state === 'CLEARED' ? ' — cleared: ' + a.cleared_by : '')];
    cells.forEach((t, i) => {
      const td = document.createElement('td');
      td.textContent = t;
      if (i === 1) td.className = 'sev';
      tr.appendChild(td);
    });
    const td = document.createElement('td');
    if (!a.acknowledged) {
      const ack = document.createElement('button');
      ack.type = 'button'; ack.textContent = 'ack'; ack.className = 'alarm-ack';
      ack.disabled = $('estop').disabled;  // commands off: no ack either
      ack.onclick = () => send('ack_alarm', { source: a.source, code: a.code }, 'ack-alarm');
      td.appendChild(ack);
    }
    const mute = document.createElement('button');
    mute.type = 'button'; mute.textContent = isMuted ? 'unmute' : 'mute'; mute.className = 'alarm-mute';
    mute.onclick = () => {
      if (isMuted) muted.delete(muteKey); else muted.set(muteKey, Date.now() + MUTE_MS);
      showAlarms(state.alarms);
    };
    td.appendChild(mute);
    tr.appendChild(td);
    rows.push(tr);
  }
  body.replaceChildren(...rows);
  state.alarms = list || [];
  const unacked = state.alarms.filter((a) => !a.acknowledged).length;
  const active = state.alarms.filter((a) => a.state === 'ACTIVE').length;
  setText('alarm-count', state.alarms.length === 0 ? 'none'
    : active + ' active, ' + unacked + ' not acknowledged', unacked > 0 ? 'bad' : active > 0 ? 'warn' : 'good');
}

const CONTROL_IDS = ['estop', 'reset', 'stop', 'park', 'unpark', 'star-search', 'star-list', 'track-star', 'ra',
  'dec', 'radec-frame', 'track-radec', 'body-select', 'track-body', 'slew-az', 'slew-alt', 'slew', 'law-select', 'law-switch', 'off-az', 'off-alt', 'offset-set'];

// Who the token is (GET /api/whoami): {name, role}, null before it is known or when refused.
async function whoami() {
  state.who = null;
  if (state.info.read_only || !state.token) return;
  try {
    const r = await fetch('/api/whoami', { headers: { 'Authorization': 'Bearer ' + state.token } });
    const j = await r.json();
    state.who = r.ok ? j : { error: j.error || ('HTTP ' + r.status) };
  } catch (e) {
    state.who = { error: e.message };
  }
}

function applyAccess() {
  const ro = state.info.read_only;
  const who = state.who;
  const usable = !ro && state.token.length > 0 && !!who && who.role === 'operator';
  for (const id of CONTROL_IDS) $(id).disabled = !usable;
  $('token-box').hidden = ro;
  const a = $('access');
  if (ro) {
    a.textContent = 'read-only: lmt-web runs without an operator token; commands are off';
    a.className = 'ro';
  } else if (!state.token) {
    a.textContent = 'enter your token to command';
    a.className = 'warn';
  } else if (!who || who.error) {
    a.textContent = 'token refused: ' + (who ? who.error : 'not checked yet');
    a.className = 'bad';
  } else if (!usable) {
    a.textContent = who.name + ' (observer): commands are off';
    a.className = 'ro';
  } else {
    a.textContent = who.name + ' (operator)';
    a.className = 'good';
  }
  if (state.alarms) showAlarms(state.alarms);  // their ack buttons follow the access
}

// ---- commands ------------------------------------------------------------------------------
// What an ETA means for a command, as lmtctl says it (common/client/format.cpp, eta_text).
function etaText(command, eta) {
  const what = command === 'park' ? 'parked' : command === 'mirror-focal-length' ? 'mirror READY'
    : command === 'track' || command === 'slew' ? 'on target' : 'done';
  return what + ' in ~' + eta.toFixed(1) + ' s';
}

function ackText(j) {
  const seq = (j.acks || []).map((a) => a.state + (a.owner ? ' by ' + a.owner : '') +
    (a.operator ? ' for ' + a.operator : '') +
    (a.expected_duration_s > 0 ? ', ' + etaText(j.name, a.expected_duration_s) : '') +
    (a.reason ? ': ' + a.reason : '')).join(' → ');
  let t = j.name ? j.name + ': ' : '';
  t += seq || '(no ack)';
  if (j.error) t += '\nrefused: ' + j.error;
  return t;
}

async function send(name, args, outId) {
  const out = $(outId);
  if (state.info.read_only) { out.textContent = 'read-only'; return null; }
  out.textContent = name + ': sent…';
  out.className = 'ack';
  try {
    const r = await fetch('/api/commands', {
      method: 'POST',
      headers: { 'Content-Type': 'application/json', 'Authorization': 'Bearer ' + state.token },
      body: JSON.stringify({ mount: state.mount, name: name, args: args }),
    });
    const j = await r.json();
    out.textContent = ackText(Object.assign({ name: name }, j));
    out.className = 'ack ' + (r.ok ? 'good' : 'bad');
    return j;
  } catch (e) {
    out.textContent = name + ': ' + e;
    out.className = 'ack bad';
    return null;
  }
}

function number(id, outId) {
  const v = $(id).value.trim();
  const x = Number(v);
  if (v === '' || !isFinite(x)) {
    $(outId).textContent = id + ': "' + v + '" is not a number';
    $(outId).className = 'ack bad';
    return null;
  }
  return x;
}

function wireControls() {
  $('estop').onclick = () => send('estop', {}, 'ack-basic');
  $('reset').onclick = () => send('reset', {}, 'ack-basic');
  $('stop').onclick = () => send('stop', {}, 'ack-basic');
  $('park').onclick = () => send('park', {}, 'ack-basic');
  $('unpark').onclick = () => send('unpark', {}, 'ack-basic');
  $('track-star').onclick = () => {
    const name = $('star-list').value;
    if (!name) { $('ack-track-star').textContent = 'choose a star'; return; }
    send('track', { star: name }, 'ack-track-star');
  };
  $('track-body').onclick = () => send('track', { body: $('body-select').value }, 'ack-track-body');
  $('track-radec').onclick = () => {
    // As typed: the owner parses RA/Dec (10h08m22.3s, +11:58:02, degrees) and says what is wrong.
    const ra = $('ra').value.trim(), dec = $('dec').value.trim();
    if (ra === '' || dec === '') {
      $('ack-track-radec').textContent = 'give RA and Dec';
      $('ack-track-radec').className = 'ack bad';
      return;
    }
    send('track', { ra: ra, dec: dec, frame: $('radec-frame').value }, 'ack-track-radec');
  };
  $('slew').onclick = () => {
    const az = number('slew-az', 'ack-slew'), alt = number('slew-alt', 'ack-slew');
    if (az !== null && alt !== null) send('slew', { az_deg: az, alt_deg: alt }, 'ack-slew');
  };
  $('law-switch').onclick = () => send('controller', { controller: $('law-select').value }, 'ack-law');
  $('offset-set').onclick = () => {
    const a = number('off-az', 'ack-offset'), b = number('off-alt', 'ack-offset');
    if (a !== null && b !== null) send('offset', { daz_arcsec: a, dalt_arcsec: b }, 'ack-offset');
  };
  $('star-search').oninput = fillStars;
  $('star-list').onchange = () => loadSky($('star-list').value);
  $('token-use').onclick = () => {
    state.token = $('token').value.trim();
    sessionStorage.setItem('lmt-token', state.token);
    whoami().then(applyAccess);
  };
  $('mount').onchange = () => selectMount($('mount').value);
}

function fillStars() {
  const q = $('star-search').value.trim().toLowerCase();
  const list = $('star-list');
  const keep = list.value;
  list.innerHTML = '';
  for (const s of state.catalogue) {
    if (q && !s.name.toLowerCase().includes(q)) continue;
    const o = document.createElement('option');
    o.value = s.name;
    o.textContent = s.name + '  (V ' + s.vmag.toFixed(2) + ')';
    list.appendChild(o);
    if (list.options.length >= 200) break;
  }
  if (keep) list.value = keep;
  if (!list.value && list.options.length > 0 && q) list.selectedIndex = 0;
}

// ---- charts --------------------------------------------------------------------------------
let errPlot = null, tauPlot = null;
function makePlot(el, labels) {
  const w = Math.max(300, el.clientWidth || 400);
  return new uPlot({
    width: w, height: 180,
    scales: { x: { time: true } },
    series: [{}, { label: labels[0], stroke: '#4fc3f7', width: 1.5 }, { label: labels[1], stroke: '#ffb74d', width: 1.5 }],
    axes: [{ stroke: '#8a9bb0', grid: { stroke: '#263140' } }, { stroke: '#8a9bb0', grid: { stroke: '#263140' }, size: 60 }],
    legend: { live: false },
  }, [[], [], []], el);
}

function pushSeries(series, t, a, b) {
  series[0].push(t); series[1].push(a); series[2].push(b);
  while (series[0].length > 0 && series[0][0] < t - WINDOW_S) { series[0].shift(); series[1].shift(); series[2].shift(); }
}

let chartsDue = false;
function redrawCharts() {
  chartsDue = false;
  if (errPlot) errPlot.setData(state.err);
  if (tauPlot) tauPlot.setData(state.tau);
}

// ---- sky plot ------------------------------------------------------------------------------
const R = 100;
function skyXY(az, alt) {
  const r = R * (90 - Math.max(-5, alt)) / 90;
  const a = az * Math.PI / 180;
  return [-r * Math.sin(a), -r * Math.cos(a)];  // north up, east left
}
const SVG = 'http://www.w3.org/2000/svg';
function svgEl(tag, attrs, parent) {
  const e = document.createElementNS(SVG, tag);
  for (const k in attrs) e.setAttribute(k, attrs[k]);
  parent.appendChild(e);
  return e;
}

function drawSky() {
  const svg = $('sky');
  while (svg.firstChild) svg.removeChild(svg.firstChild);
  for (const alt of [0, 30, 60]) svgEl('circle', { cx: 0, cy: 0, r: R * (90 - alt) / 90, fill: 'none', stroke: '#263140' }, svg);
  for (const [lbl, az] of [['N', 0], ['E', 90], ['S', 180], ['W', 270]]) {
    const [x, y] = skyXY(az, -9);
    svgEl('text', { x: x - 3, y: y + 3 }, svg).textContent = lbl;
  }
  const sky = state.sky;
  if (!sky) return;
  const L = sky.limits;
  // the cable wrap: azimuths the axis reaches on two turns (its range is wider than 360 deg)
  const span = L.azimuth_range_deg[1] - L.azimuth_range_deg[0];
  if (span > 360) {
    const from = wrap360(L.azimuth_range_deg[0] + 360), to = wrap360(L.azimuth_range_deg[1]);
    const [x1, y1] = skyXY(from, -3), [x2, y2] = skyXY(to, -3);
    const large = wrap360(to - from) > 180 ? 1 : 0;
    svgEl('path', { id: 'sky-wrap', d: `M ${x1} ${y1} A ${R * 93 / 90} ${R * 93 / 90} 0 ${large} 0 ${x2} ${y2}`,
      fill: 'none', stroke: '#7e57c2', 'stroke-width': 3 }, svg);
  }
  svgEl('circle', { id: 'sky-alt-limit', cx: 0, cy: 0, r: R * (90 - L.min_altitude_deg) / 90, fill: 'none',
    stroke: '#ff6b6b', 'stroke-dasharray': '4 3' }, svg);
  svgEl('circle', { id: 'sky-keyhole', cx: 0, cy: 0, r: Math.max(2, R * L.keyhole_radius_deg / 90), fill: '#ff6b6b33',
    stroke: '#ff6b6b' }, svg);
  if (sky.path) {
    const pts = sky.path.path.filter((p) => p[2] > -1).map((p) => skyXY(p[1], p[2]).join(',')).join(' ');
    svgEl('polyline', { id: 'sky-path', points: pts, fill: 'none', stroke: '#4fc3f7', 'stroke-width': 1.2 }, svg);
    for (const k of sky.path.keyholes) {
      const seg = sky.path.path.filter((p) => p[0] >= k.enter_s - 120 && p[0] <= k.leave_s + 120);
      if (seg.length > 1)
        svgEl('polyline', { points: seg.map((p) => skyXY(p[1], p[2]).join(',')).join(' '), fill: 'none',
          stroke: '#ff6b6b', 'stroke-width': 2.5 }, svg);
    }
    const p0 = sky.path.path[0];
    if (p0) { const [x, y] = skyXY(p0[1], p0[2]); svgEl('text', { x: x + 3, y: y - 3 }, svg).textContent = 'now'; }
  }
  drawMount();
  $('sky-legend').textContent =
    'blue: ' + (sky.path ? sky.path.target + ', next ' + (sky.path.path.length > 1 ? ((sky.path.path.at(-1)[0]) / 3600).toFixed(1) : 0) + ' h' : 'no target') +
    (sky.path && sky.path.keyholes.length ? ' (red: keyhole)' : '') +
    ' · green: mount · orange cross: reference · dashed red: altitude limit ' + L.min_altitude_deg + '°' +
    ' · red disc: zenith keyhole ' + L.keyhole_radius_deg.toFixed(3) + '°' +
    ' · purple: cable wrap ' + L.azimuth_range_deg[0] + '°…' + L.azimuth_range_deg[1] + '° (azimuths reached on two turns)';
}

// The mount's position and the reference on the sky plot, moved at each status.
function drawMount() {
  const svg = $('sky');
  const s = state.last && state.last.status;
  if (!s) return;
  let ref = $('sky-ref'), mount = $('sky-mount');
  if (!ref) ref = svgEl('path', { id: 'sky-ref', stroke: '#ffb74d', 'stroke-width': 1.2 }, svg);
  if (!mount) mount = svgEl('circle', { id: 'sky-mount', r: 3.5, fill: '#5fd38d' }, svg);
  const [rx, ry] = skyXY(s.ref_deg[0], s.ref_deg[1]);
  ref.setAttribute('d', `M ${rx - 4} ${ry} H ${rx + 4} M ${rx} ${ry - 4} V ${ry + 4}`);
  const [mx, my] = skyXY(wrap360(s.q_deg[0]), s.q_deg[1]);
  mount.setAttribute('cx', mx);
  mount.setAttribute('cy', my);
}

async function loadSky(star) {
  try {
    let url = '/api/sky?mount=' + encodeURIComponent(state.mount);
    if (star) url += '&star=' + encodeURIComponent(star);
    state.sky = await getJson(url);
    drawSky();
  } catch (e) {
    console.warn('sky: ' + e.message);
  }
}

// ---- status --------------------------------------------------------------------------------
function showStatus(msg) {
  state.last = msg;
  const s = msg.status;
  setText('mode', s.mode, s.mode === 'FAULT' ? 'bad' : s.mode === 'TRACKING' ? 'good' : '');
  setText('law', s.controller);
  setText('target', s.target || '–');
  setText('on-target', s.on_target ? 'ON TARGET' : 'no', s.on_target ? 'good' : '');
  // The planned motion under way (ControllerStatus.eta_s), as lmtctl status says it.
  const kind = s.track_id ? 'track' : s.target === 'park' ? 'park' : s.motion_command ? 'slew' : 'stop';
  setText('eta', s.eta_s === null || s.eta_s === undefined ? '–'
    : etaText(kind, s.eta_s) + (s.motion_command ? ', command ' + s.motion_command : ''));
  setText('az', fmt(wrap360(s.q_deg[0]), 5) + '°');
  setText('alt', fmt(s.q_deg[1], 5) + '°');
  setText('az-axis', fmt(s.q_deg[0], 3) + '°');
  setText('offset', fmt(s.offset_arcsec[0], 1) + '″ / ' + fmt(s.offset_arcsec[1], 1) + '″');
  setText('err-az', fmt(s.err_arcsec[0], 3) + '″');
  setText('err-alt', fmt(s.err_arcsec[1], 3) + '″');
  setText('estop-state', s.estop ? 'ESTOP' : 'clear', s.estop ? 'bad' : 'good');
  setText('parked', s.parked ? 'parked' : 'no');
  setText('fault', s.fault ? (s.fault_code + ': ' + s.fault_reason) : 'none', s.fault ? 'bad' : '');
  setText('utc', (s.utc || s.status_utc) + (s.t_s !== null ? '  (t = ' + fmt(s.t_s, 1) + ' s)' : ''));
  const l = s.loop;
  if (l) {
    setText('lat-p50', fmt(l.latency_us_p50, 0) + ' µs');
    setText('lat-p99', fmt(l.latency_us_p99, 0) + ' µs');
    setText('lat-max', fmt(l.latency_us_max, 0) + ' µs');
    setText('misses', String(l.deadline_misses) + (l.steps ? ' (' + (100 * l.deadline_misses / l.steps).toFixed(2) + ' %)' : ''));
    setText('steps', String(l.steps));
    setText('overruns', String(l.overruns));
  }
  if (s.mirror) showMirror(s.mirror);
  showSkyReadout(s.sky);
  if (s.recording !== undefined) showRecording(s.recording, s.recorders || []);
  const t = Date.parse(s.utc || s.status_utc) / 1000;
  if (isFinite(t)) {
    pushSeries(state.err, t, s.err_arcsec[0], s.err_arcsec[1]);
    if (msg.tau_nm) pushSeries(state.tau, t, msg.tau_nm[0], msg.tau_nm[1]);
    if (!chartsDue) { chartsDue = true; requestAnimationFrame(redrawCharts); }
  }
  drawMount();
  if (s.target !== state.skyTarget) { state.skyTarget = s.target; loadSky(); }
}

// Where the mount points on the sky: lmt-ephemeris's SkyReadout ("sky" in /api/status), as lmtctl
// status shows it; hours for RA, HA and LST.
function showSkyReadout(k) {
  if (!k) {
    for (const id of ['sky-icrs', 'sky-app', 'sky-ha', 'sky-lst', 'sky-airmass', 'sky-pa', 'sky-error', 'sky-atm'])
      setText(id, 'no SkyReadout (is lmt-ephemeris running?)');
    return;
  }
  setText('sky-icrs', fmt(k.ra_icrs_deg / 15, 6) + ' h / ' + fmt(k.dec_icrs_deg, 5) + '°');
  setText('sky-app', fmt(k.ra_app_deg / 15, 6) + ' h / ' + fmt(k.dec_app_deg, 5) + '°');
  setText('sky-ha', fmt(k.ha_deg / 15, 4) + ' h');
  setText('sky-lst', fmt(k.lst_deg / 15, 4) + ' h');
  setText('sky-airmass', k.airmass === null ? 'below the horizon' : fmt(k.airmass, 3));
  setText('sky-pa', fmt(k.parallactic_deg, 2) + '°');
  setText('sky-error', k.on_sky_error_arcsec === null ? '– (no target)' : fmt(k.on_sky_error_arcsec, 3) + '″');
  setText('sky-atm', k.atmosphere + (k.pointing_model !== 'none' ? '; model ' + k.pointing_model : ''));
}

// The recorder's health (RecorderHealth): the worst state heard first, as lmtctl status says it.
function showRecording(summary, recorders) {
  if (summary === 'NONE') { setText('record', 'NONE: no recorder heard, nothing is being recorded', 'bad'); return; }
  const r = recorders.find(x => x.state === summary) || recorders[0];
  let text = summary + ' ' + r.recorder + ', ' + fmt(r.rows_per_s, 0) + ' rows/s, lag ' + fmt(r.lag_s, 2) + ' s';
  if (r.reason) text += ' (' + r.reason + (r.text ? ': ' + r.text : '') + ')';
  setText('record', text, summary === 'RECORDING' ? 'good' : 'bad');
}

function showMirror(m) {
  setText('mirror-state', m.state);
  setText('mirror-ready', m.ready ? 'READY' : 'no', m.ready ? 'good' : '');
  setText('mirror-eta', m.eta_s === null || m.eta_s === undefined ? '–' : etaText('mirror-focal-length', m.eta_s));
  setText('mirror-rate', fmt(m.omega_rad_s, 5) + ' rad/s');
  setText('mirror-focal', fmt(m.focal_error_um, 3) + ' µm' + (m.depth_of_focus_um ? ' (±' + fmt(m.depth_of_focus_um, 2) + ')' : ''));
}

function addLine(text, cls) {
  const ul = $('events');
  const li = document.createElement('li');
  li.textContent = text;
  li.className = cls;
  ul.insertBefore(li, ul.firstChild);
  while (ul.children.length > 200) ul.removeChild(ul.lastChild);
}
const eventText = (e) => (e.utc || '-') + ' ' + e.severity + ' ' + e.source + ' ' + e.code + ': ' + e.text;

// ---- stream and mounts -----------------------------------------------------------------------
let source = null;
function connect() {
  source = new EventSource('/api/stream');
  source.onopen = () => setText('link', 'live', 'good');
  source.onerror = () => setText('link', 'reconnecting…', 'bad');
  source.addEventListener('status', (ev) => {
    const m = JSON.parse(ev.data);
    noteMount(m.mount);
    if (m.mount === state.mount) {
      showStatus(m);
      showPlan(m.plan);
      const sig = JSON.stringify(m.status.alarms);
      if (sig !== state.alarmSig) { state.alarmSig = sig; showAlarms(m.status.alarms); }
    }
  });
  source.addEventListener('mirror', (ev) => {
    const m = JSON.parse(ev.data);
    if (m.mount === state.mount) showMirror(m.mirror);
  });
  source.addEventListener('event', (ev) => {
    const e = JSON.parse(ev.data);
    if (e.mount === state.mount) addLine(eventText(e), e.severity);
  });
  source.addEventListener('ack', (ev) => {
    const a = JSON.parse(ev.data);
    if (a.mount === state.mount)
      addLine((a.utc || '-') + ' ACK ' + a.state + ' by ' + a.owner + (a.operator ? ' for ' + a.operator : '') +
        ' (' + a.command_id + ')' + (a.reason ? ': ' + a.reason : ''), 'ack');
  });
}

// The night plan run on the mount (lmtctl plan; client::plan_json): its step, last ack and ETA.
function showPlan(p) {
  if (!p) {
    setText('plan-name', 'none');
    for (const id of ['plan-state', 'plan-operator', 'plan-step', 'plan-eta']) setText(id, '–', '');
    return;
  }
  const running = p.state === 'RUNNING';
  setText('plan-name', p.plan + (p.utc ? ' (' + p.utc + ')' : ''));
  setText('plan-state', p.lost ? 'LOST: not heard for ' + fmt(p.heard_s_ago, 0) + ' s' : p.state,
    p.lost || p.state === 'STOPPED' || p.state === 'ABORTED' ? 'bad' : running ? 'warn' : 'good');
  setText('plan-operator', p.operator_name || '–');
  setText('plan-step', p.step + '/' + p.steps + (p.step_text ? ' ' + p.step_text : '') +
    (p.step_ack ? ': ' + p.step_ack : '') + (p.reason ? ' — ' + p.reason : ''));
  setText('plan-eta', running && p.eta_s !== null ? 'ends in ≥ ' + fmt(p.eta_s, 0) + ' s' : '–');
}

const knownMounts = new Set();
function noteMount(id) {
  if (knownMounts.has(id)) return;
  knownMounts.add(id);
  const sel = $('mount');
  const o = document.createElement('option');
  o.value = id; o.textContent = id;
  sel.appendChild(o);
  sel.value = state.mount;
  $('mount-box').hidden = knownMounts.size < 2;
}

async function selectMount(id) {
  state.mount = id;
  setText('mount-name', knownMounts.size < 2 ? 'mount ' + id : '');
  showPlan(null);
  state.alarmSig = undefined;
  showAlarms([]);
  state.err = [[], [], []]; state.tau = [[], [], []];
  state.skyTarget = undefined;
  $('events').innerHTML = '';
  try {
    const ev = await getJson('/api/events?mount=' + encodeURIComponent(id));
    for (const e of ev.events) addLine(eventText(e), e.severity);
  } catch (e) {
    console.warn('events: ' + e.message);
  }
}

async function main() {
  wireControls();
  state.info = await getJson('/api/info');
  await whoami();
  applyAccess();
  state.mount = state.info.default_mount;
  for (const m of state.info.mounts) noteMount(m);
  if (!knownMounts.has(state.mount) && state.info.mounts.length > 0) state.mount = state.info.mounts[0];
  await selectMount(state.mount);
  errPlot = makePlot($('chart-err'), ['azimuth', 'altitude']);
  tauPlot = makePlot($('chart-tau'), ['azimuth', 'altitude']);
  state.catalogue = await getJson('/api/catalogue');
  fillStars();
  drawSky();
  connect();
  setInterval(() => loadSky(state.skyTarget ? undefined : $('star-list').value || undefined), 30000);
  setInterval(() => showAlarms(state.alarms), 30000);  // a mute that ran out flashes again
}

main().catch((e) => { setText('link', 'error: ' + e.message, 'bad'); });
