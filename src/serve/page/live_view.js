// The live view's script (inlined into live_view.html at build time). Plain
// JavaScript and Canvas 2D, drawn by hand: a perspective view of every body
// (measured and predicted markers, body axes, the 95% position ellipse, a
// fading trail), a panel per body and the run's counters.
'use strict';

const TRAIL_POINTS = 300;        // positions kept per body
const SOLVE_SAMPLES = 600;       // tick times kept per body for the histogram
const HISTOGRAM_BINS = 24;
const CHI2_95 = { 2: 5.991, 3: 7.815 };  // 95% quantiles, 2 and 3 degrees of freedom
const BODY_COLOURS = ['#3f51b5', '#00897b', '#8e24aa', '#6d4c41', '#c2185b', '#546e7a'];
const AXIS_COLOURS = ['#d32f2f', '#2e7d32', '#1565c0'];
const MEASURED = '#1b9e3e';
const PREDICTED = '#f07d00';

const bodies = new Map();  // name -> body state
let tickCount = 0;
let lastTick = null;
let estimateCount = 0;
let ended = false;
let dirty = true;

const $ = (id) => document.getElementById(id);
const setText = (id, value) => { $(id).textContent = String(value); };

// ---- vectors, rotations, symmetric eigen-decomposition ----
const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
const add = (a, b) => [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
const scale = (a, s) => [a[0] * s, a[1] * s, a[2] * s];
const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
const norm = (a) => Math.sqrt(dot(a, a));
const unit = (a) => scale(a, 1 / (norm(a) || 1));
const finite = (v) => Array.isArray(v) && v.length >= 2 && v.every((x) => typeof x === 'number');
// The statuses without a pose: still starting, or learning the layout (--layout_from=online).
const hasPose = (status) => status !== 'uninitialized' && status !== 'calibrating';
const point3 = (v) => [v[0], v[1], v.length > 2 ? v[2] : 0];

// Columns of the rotation of the unit quaternion q = [w, x, y, z].
function rotationColumns(q) {
  const [w, x, y, z] = q;
  return [[1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)],
          [2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)],
          [2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)]];
}

// Eigenvalues and eigenvectors (columns) of a symmetric n x n matrix, Jacobi sweeps.
function symmetricEigen(matrix) {
  const n = matrix.length;
  const a = matrix.map((row) => row.slice());
  const v = a.map((row, i) => row.map((_, j) => (i === j ? 1 : 0)));
  for (let sweep = 0; sweep < 30; ++sweep) {
    let off = 0;
    for (let p = 0; p < n; ++p) for (let q = p + 1; q < n; ++q) off += a[p][q] * a[p][q];
    if (off < 1e-30) break;
    for (let p = 0; p < n; ++p) {
      for (let q = p + 1; q < n; ++q) {
        if (Math.abs(a[p][q]) < 1e-300) continue;
        const theta = (a[q][q] - a[p][p]) / (2 * a[p][q]);
        const t = Math.sign(theta || 1) / (Math.abs(theta) + Math.sqrt(theta * theta + 1));
        const c = 1 / Math.sqrt(t * t + 1);
        const s = t * c;
        for (let k = 0; k < n; ++k) {
          const akp = a[k][p], akq = a[k][q];
          a[k][p] = c * akp - s * akq;
          a[k][q] = s * akp + c * akq;
        }
        for (let k = 0; k < n; ++k) {
          const apk = a[p][k], aqk = a[q][k];
          a[p][k] = c * apk - s * aqk;
          a[q][k] = s * apk + c * aqk;
        }
        for (let k = 0; k < n; ++k) {
          const vkp = v[k][p], vkq = v[k][q];
          v[k][p] = c * vkp - s * vkq;
          v[k][q] = s * vkp + c * vkq;
        }
      }
    }
  }
  return { values: a.map((row, i) => Math.max(0, row[i])), vectors: v };
}

// The position block (x, y[, z]) of the wire covariance, or null.
function positionCovariance(covariance, planar) {
  if (!covariance || !Array.isArray(covariance.order) || !Array.isArray(covariance.matrix)) return null;
  const names = planar ? ['x_m', 'y_m'] : ['x_m', 'y_m', 'z_m'];
  const index = names.map((name) => covariance.order.indexOf(name));
  if (index.some((i) => i < 0)) return null;
  const block = index.map((r) => index.map((c) => covariance.matrix[r][c]));
  return block.every((row) => row.every((x) => typeof x === 'number' && isFinite(x))) ? block : null;
}

// ---- percentiles and the histogram of tick time ----
function percentile(sorted, fraction) {
  if (sorted.length === 0) return 0;
  const rank = Math.min(sorted.length, Math.max(1, Math.ceil(fraction * sorted.length)));
  return sorted[rank - 1];
}

function drawHistogram(canvas, samples) {
  const context = fitCanvas(canvas);
  const width = canvas.clientWidth, height = canvas.clientHeight;
  context.clearRect(0, 0, width, height);
  const sorted = samples.slice().sort((a, b) => a - b);
  const p50 = percentile(sorted, 0.5), p99 = percentile(sorted, 0.99);
  const top = Math.max(p99 * 1.25, sorted.length ? sorted[0] * 1.5 : 1, 1);
  const bins = new Array(HISTOGRAM_BINS).fill(0);
  for (const us of sorted) bins[Math.min(HISTOGRAM_BINS - 1, Math.floor((us / top) * HISTOGRAM_BINS))] += 1;
  const most = Math.max(1, ...bins);
  const plot = { left: 4, right: width - 4, top: 4, bottom: height - 16 };
  const binWidth = (plot.right - plot.left) / HISTOGRAM_BINS;
  context.fillStyle = '#90a4ae';
  bins.forEach((count, i) => {
    const h = (count / most) * (plot.bottom - plot.top);
    context.fillRect(plot.left + i * binWidth + 1, plot.bottom - h, binWidth - 2, h);
  });
  const x = (us) => plot.left + Math.min(1, us / top) * (plot.right - plot.left);
  context.font = '10px system-ui, sans-serif';
  [[p50, '#1565c0', 'p50'], [p99, '#c62828', 'p99']].forEach(([us, colour, name]) => {
    context.strokeStyle = colour;
    context.beginPath();
    context.moveTo(x(us), plot.top);
    context.lineTo(x(us), plot.bottom);
    context.stroke();
    context.fillStyle = colour;
    context.fillText(name, Math.min(x(us) + 2, plot.right - 18), plot.top + (name === 'p50' ? 10 : 22));
  });
  context.fillStyle = '#6b7480';
  context.fillText('0', plot.left, height - 3);
  const label = `${top.toFixed(0)} us`;
  context.fillText(label, plot.right - context.measureText(label).width, height - 3);
  context.fillText(`last ${sorted.length} ticks`, (width - 60) / 2, height - 3);
  return { p50, p99 };
}

// ---- the bodies ----
function bodyState(name) {
  if (bodies.has(name)) return bodies.get(name);
  $('empty').style.display = 'none';
  const colour = BODY_COLOURS[bodies.size % BODY_COLOURS.length];
  const panel = document.createElement('section');
  panel.className = 'body-panel';
  panel.dataset.body = name;
  panel.innerHTML = `<h2><span><i class="swatch"></i><span class="name"></span></span>
      <span class="status">-</span></h2>
    <dl><dt>tick</dt><dd class="tick">-</dd>
        <dt>capture time</dt><dd class="time">-</dd>
        <dt>markers</dt><dd class="markers">-</dd>
        <dt>position</dt><dd class="position">-</dd>
        <dt>95% ellipse</dt><dd class="ellipse">-</dd>
        <dt>tick time</dt><dd class="solve">-</dd></dl>
    <canvas class="histogram"></canvas>`;
  panel.querySelector('.swatch').style.background = colour;
  panel.querySelector('.name').textContent = name;
  $('bodies').appendChild(panel);
  const body = { name, colour, panel, trail: [], solve: [], estimate: null, planar: true };
  bodies.set(name, body);
  return body;
}

function onEstimate(estimate) {
  estimateCount += 1;
  if (estimate.tick !== lastTick) {
    tickCount += 1;
    lastTick = estimate.tick;
  }
  const body = bodyState(String(estimate.body));
  const markers = Object.entries(estimate.markers || {});
  body.planar = markers.every(([, m]) => !Array.isArray(m.position_m) || m.position_m.length === 2);
  body.estimate = estimate;
  const pose = estimate.pose || {};
  const position = [pose.x_m, pose.y_m, pose.z_m];
  if (hasPose(estimate.status) && position.every((x) => typeof x === 'number')) {
    body.trail.push(position);
    if (body.trail.length > TRAIL_POINTS) body.trail.shift();
  }
  if (typeof estimate.solve_us === 'number') {
    body.solve.push(estimate.solve_us);
    if (body.solve.length > SOLVE_SAMPLES) body.solve.shift();
  }
  setText('tick-count', tickCount);
  setText('estimate-count', estimateCount);
  dirty = true;
}

function updatePanel(body) {
  const e = body.estimate;
  if (!e) return;
  const q = (selector) => body.panel.querySelector(selector);
  const status = q('.status');
  status.textContent = e.status;
  status.className = `status ${e.status}`;
  q('.tick').textContent = e.tick;
  q('.time').textContent = typeof e.time_s === 'number' ? `${e.time_s.toFixed(2)} s` : '-';
  const markers = Object.values(e.markers || {});
  const seen = markers.filter((m) => m.source === 'measured').length;
  q('.markers').textContent = `${seen} seen, ${markers.length - seen} predicted (of ${markers.length})`;
  const pose = e.pose || {};
  q('.position').textContent = !hasPose(e.status) || typeof pose.x_m !== 'number' ? '-'
    : `${pose.x_m.toFixed(3)}, ${pose.y_m.toFixed(3)}${body.planar ? '' : ', ' + pose.z_m.toFixed(3)} m`;
  const cov = positionCovariance(e.covariance, body.planar);
  if (cov) {
    const k = Math.sqrt(CHI2_95[cov.length]);
    const axes = symmetricEigen(cov).values.map((l) => (k * Math.sqrt(l) * 1e3).toFixed(2));
    q('.ellipse').textContent = `semi-axes ${axes.join(' x ')} mm`;
  } else {
    q('.ellipse').textContent = '-';
  }
  const { p50, p99 } = drawHistogram(q('.histogram'), body.solve);
  q('.solve').textContent = `p50 ${p50.toFixed(0)} us, p99 ${p99.toFixed(0)} us`;
}

// ---- the 3D view ----
const camera = { azimuth: -2.2, elevation: 0.6, zoom: 1, target: [0, 0, 0], distance: 2 };

function fitCanvas(canvas) {
  const ratio = window.devicePixelRatio || 1;
  const width = Math.max(1, Math.round(canvas.clientWidth * ratio));
  const height = Math.max(1, Math.round(canvas.clientHeight * ratio));
  if (canvas.width !== width || canvas.height !== height) {
    canvas.width = width;
    canvas.height = height;
  }
  const context = canvas.getContext('2d');
  context.setTransform(ratio, 0, 0, ratio, 0, 0);
  return context;
}

// Follows the bodies: the target is the centre of their current positions,
// the distance fits their trails and markers around it (times the user's zoom).
function frameScene() {
  const points = [], current = [];
  for (const body of bodies.values()) {
    points.push(...body.trail);
    if (body.trail.length > 0 && body.estimate && hasPose(body.estimate.status)) {
      current.push(body.trail[body.trail.length - 1]);
    }
    for (const m of Object.values((body.estimate || {}).markers || {})) {
      if (finite(m.position_m)) points.push(point3(m.position_m));
    }
  }
  if (points.length === 0) return;
  const around = current.length > 0 ? current : points;
  const centre = scale(around.reduce((sum, p) => add(sum, p), [0, 0, 0]), 1 / around.length);
  const radius = Math.max(0.05, ...points.map((p) => norm(sub(p, centre))));
  const blend = camera.framed ? 0.15 : 1;
  camera.target = add(camera.target, scale(sub(centre, camera.target), blend));
  camera.distance += (radius * 1.4 - camera.distance) * blend;
  camera.framed = true;
}

function makeProjector(width, height) {
  const up = [0, 0, 1];
  const distance = camera.distance * camera.zoom;
  const ce = Math.cos(camera.elevation), se = Math.sin(camera.elevation);
  const eye = add(camera.target, scale([ce * Math.cos(camera.azimuth), ce * Math.sin(camera.azimuth), se], distance));
  const forward = unit(sub(camera.target, eye));
  const right = unit(Math.abs(dot(forward, up)) > 0.999 ? cross(forward, [0, 1, 0]) : cross(forward, up));
  const cameraUp = cross(right, forward);
  const focal = 0.9 * Math.min(width, height);
  return (p) => {
    const d = sub(p, eye);
    const z = dot(d, forward);
    if (z <= distance * 0.02) return null;
    return [width / 2 + (focal * dot(d, right)) / z, height / 2 - (focal * dot(d, cameraUp)) / z];
  };
}

function polyline(context, project, points, colour, width) {
  context.strokeStyle = colour;
  context.lineWidth = width;
  context.beginPath();
  let open = false;
  for (const p of points) {
    const s = project(p);
    if (!s) { open = false; continue; }
    if (open) context.lineTo(s[0], s[1]); else context.moveTo(s[0], s[1]);
    open = true;
  }
  context.stroke();
}

// Grid lines 1, 2 or 5 times a power of ten apart, about a tenth of the view.
function drawGrid(context, project) {
  const rough = (camera.distance * camera.zoom) / 10;
  const decade = Math.pow(10, Math.floor(Math.log10(rough)));
  const spacing = decade * [1, 2, 5, 10].find((m) => m * decade >= rough);
  const z = Math.min(0, ...[...bodies.values()].flatMap((b) => b.trail.map((p) => p[2])));
  const cx = Math.round(camera.target[0] / spacing) * spacing, cy = Math.round(camera.target[1] / spacing) * spacing;
  const n = 15;
  // Each line in short pieces, so that the part behind the camera is left out
  // and the rest still drawn.
  const line = (x0, y0, x1, y1) => {
    const points = [];
    for (let s = 0; s <= 2 * n; ++s) points.push([x0 + ((x1 - x0) * s) / (2 * n), y0 + ((y1 - y0) * s) / (2 * n), z]);
    return points;
  };
  for (let i = -n; i <= n; ++i) {
    const colour = i === 0 ? '#b0b8c2' : '#e3e6ea';
    polyline(context, project, line(cx + i * spacing, cy - n * spacing, cx + i * spacing, cy + n * spacing), colour, 1);
    polyline(context, project, line(cx - n * spacing, cy + i * spacing, cx + n * spacing, cy + i * spacing), colour, 1);
  }
  context.fillStyle = '#8a939e';
  context.font = '11px system-ui, sans-serif';
  context.fillText(`grid ${spacing >= 1 ? spacing.toFixed(0) + ' m' : (spacing * 100).toFixed(spacing >= 0.01 ? 0 : 1) + ' cm'}`, 8, 16);
}

function drawBody(context, project, body) {
  const e = body.estimate;
  // Trail: older segments fade out.
  for (let i = 1; i < body.trail.length; ++i) {
    context.globalAlpha = 0.85 * (i / body.trail.length);
    polyline(context, project, [body.trail[i - 1], body.trail[i]], body.colour, 2);
  }
  context.globalAlpha = 1;
  if (!e) return;
  const pose = e.pose || {};
  const centre = [pose.x_m, pose.y_m, pose.z_m];
  const markers = Object.values(e.markers || {}).filter((m) => finite(m.position_m));
  const initialised = hasPose(e.status) && centre.every((x) => typeof x === 'number');
  if (initialised) {
    // Body axes, as long as the body is large.
    const size = Math.max(0.03, ...markers.map((m) => norm(sub(point3(m.position_m), centre))));
    if (Array.isArray(pose.q_wxyz) && pose.q_wxyz.every((x) => typeof x === 'number')) {
      rotationColumns(pose.q_wxyz).forEach((axis, i) => {
        if (body.planar && i === 2) return;
        polyline(context, project, [centre, add(centre, scale(axis, size * 1.3))], AXIS_COLOURS[i], 2.5);
      });
    }
    // The 95% position ellipse (planar) or the principal ellipses of the ellipsoid (spatial).
    const cov = positionCovariance(e.covariance, body.planar);
    if (cov) {
      const { values, vectors } = symmetricEigen(cov);
      const k = Math.sqrt(CHI2_95[cov.length]) * ellipseScale;
      const axis = (i) => point3(vectors.map((row) => row[i] * k * Math.sqrt(values[i])));
      const pairs = cov.length === 2 ? [[0, 1]] : [[0, 1], [1, 2], [0, 2]];
      for (const [i, j] of pairs) {
        const ring = [];
        for (let s = 0; s <= 48; ++s) {
          const t = (2 * Math.PI * s) / 48;
          ring.push(add(centre, add(scale(axis(i), Math.cos(t)), scale(axis(j), Math.sin(t)))));
        }
        polyline(context, project, ring, body.colour, 1.5);
      }
    }
    const at = project(centre);
    if (at) {
      context.fillStyle = body.colour;
      context.font = 'bold 12px system-ui, sans-serif';
      context.fillText(body.name, at[0] + 8, at[1] - 8);
    }
  }
  // Markers: measured filled, predicted as rings.
  for (const m of markers) {
    const s = project(point3(m.position_m));
    if (!s) continue;
    context.beginPath();
    context.arc(s[0], s[1], 5, 0, 2 * Math.PI);
    if (m.source === 'measured') {
      context.fillStyle = MEASURED;
      context.fill();
    } else {
      context.strokeStyle = PREDICTED;
      context.lineWidth = 2.5;
      context.stroke();
    }
  }
}

// The ellipse magnification: the one chosen, or on "auto" the power of ten
// that makes the largest ellipse about 3% of the view (true size when larger).
let ellipseScale = 1;
function chooseEllipseScale() {
  const chosen = $('ellipse-scale').value;
  let largest = 0;
  for (const body of bodies.values()) {
    const cov = body.estimate && positionCovariance(body.estimate.covariance, body.planar);
    if (!cov) continue;
    const values = symmetricEigen(cov).values;
    largest = Math.max(largest, Math.sqrt(CHI2_95[cov.length] * Math.max(...values)));
  }
  const wanted = 0.03 * camera.distance * camera.zoom;
  const auto = largest > 0 ? Math.max(1, Math.pow(10, Math.ceil(Math.log10(wanted / largest)))) : 1;
  $('ellipse-auto').textContent = `auto (${auto}x)`;
  ellipseScale = chosen === 'auto' ? auto : Number(chosen);
}

function draw() {
  dirty = false;
  const canvas = $('view');
  const context = fitCanvas(canvas);
  const width = canvas.clientWidth, height = canvas.clientHeight;
  context.clearRect(0, 0, width, height);
  frameScene();
  const project = makeProjector(width, height);
  chooseEllipseScale();
  drawGrid(context, project);
  for (const body of bodies.values()) drawBody(context, project, body);
  for (const body of bodies.values()) updatePanel(body);
}

function frame() {
  if (dirty) draw();
  requestAnimationFrame(frame);
}

// ---- the run's counters ----
function onStats(stats) {
  const frames = stats.frames || {};
  setText('frames-received', frames.received ?? 0);
  setText('frames-late', frames.late ?? 0);
  setText('frames-duplicate', frames.duplicate ?? 0);
  setText('frames-malformed', frames.malformed ?? 0);
  setText('messages-dropped', (stats.serve || {}).messages_dropped ?? 0);
  let detail = '';
  if (stats.run === 'file') {
    detail = `file replay at ${stats.speed}x: tick ${stats.ticks} of ${stats.ticks_total}, ` +
             `${(stats.lag_s * 1e3).toFixed(0)} ms behind`;
  } else if (stats.run === 'live') {
    detail = `live: ${stats.ticks} ticks at ${(1 / stats.period_s).toFixed(0)} Hz, ${stats.tick_overruns} overruns`;
  }
  $('run-detail').textContent = detail;
}

function setRunState(state) {
  const element = $('run-state');
  element.textContent = state;
  element.className = state;
}

function connect() {
  fetch('stats').then((r) => r.json()).then(onStats).catch(() => {});
  const source = new EventSource('events');
  source.onopen = () => { if (!ended) setRunState('live'); };
  source.onmessage = (event) => onEstimate(JSON.parse(event.data));
  source.addEventListener('stats', (event) => onStats(JSON.parse(event.data)));
  source.addEventListener('end', () => {
    ended = true;
    source.close();
    setRunState('ended');
    draw();
  });
  source.onerror = () => { if (!ended) setRunState('reconnecting'); };
}

// ---- camera controls ----
function setUpControls() {
  const canvas = $('view');
  let drag = null;
  canvas.addEventListener('mousedown', (e) => { drag = [e.clientX, e.clientY]; canvas.style.cursor = 'grabbing'; });
  window.addEventListener('mouseup', () => { drag = null; canvas.style.cursor = 'grab'; });
  window.addEventListener('mousemove', (e) => {
    if (!drag) return;
    camera.azimuth -= (e.clientX - drag[0]) * 0.01;
    camera.elevation = Math.max(-1.55, Math.min(1.55, camera.elevation + (e.clientY - drag[1]) * 0.01));
    drag = [e.clientX, e.clientY];
    dirty = true;
  });
  canvas.addEventListener('wheel', (e) => {
    e.preventDefault();
    camera.zoom = Math.max(0.05, Math.min(50, camera.zoom * Math.exp(e.deltaY * 0.001)));
    dirty = true;
  }, { passive: false });
  const views = { '3d': [-2.2, 0.6], top: [-Math.PI / 2, 1.5707], side: [-Math.PI / 2, 0] };
  document.querySelectorAll('button[data-view]').forEach((button) => {
    button.addEventListener('click', () => {
      [camera.azimuth, camera.elevation] = views[button.dataset.view];
      dirty = true;
    });
  });
  $('ellipse-scale').addEventListener('change', () => { dirty = true; });
  window.addEventListener('resize', () => { dirty = true; });
}

setUpControls();
connect();
requestAnimationFrame(frame);
