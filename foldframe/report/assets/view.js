// foldframe results page: runs' surfaces in time (three.js), difference view, time curves, claims.
// One WebGL renderer draws every view in turn into its own 2D canvas, so any number of runs share
// one GL context and one camera.
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import { drawFitPanel } from 'foldframe/fit-panel';

const D = JSON.parse(document.getElementById('ff-data').textContent);
const $ = (id) => document.getElementById(id);
const V = D.n_vertices, T = D.times.length;
const PALETTE = ['#1f77b4', '#ff7f0e', '#2ca02c', '#d62728', '#9467bd', '#8c564b', '#e377c2', '#7f7f7f',
  '#bcbd22', '#17becf'];

function buffer(text) {
  const s = atob(text), u = new Uint8Array(s.length);
  for (let i = 0; i < s.length; i++) u[i] = s.charCodeAt(i);
  return u.buffer;
}
function codes(text, bits) { return bits === 8 ? new Uint8Array(buffer(text)) : new Uint16Array(buffer(text)); }
function linearLut(flat) {  // sRGB 0..255 table -> linear floats (three.js works in linear colour)
  const out = new Float32Array(flat.length);
  for (let i = 0; i < flat.length; i++) {
    const c = flat[i] / 255;
    out[i] = c <= 0.04045 ? c / 12.92 : Math.pow((c + 0.055) / 1.055, 2.4);
  }
  return out;
}
const LUT = Object.fromEntries(Object.entries(D.colormaps).map(([k, v]) => [k, linearLut(v)]));
const faces = D.index_bits === 16 ? new Uint16Array(buffer(D.faces)) : new Uint32Array(buffer(D.faces));
const runs = D.runs.map((r) => ({ ...r, pos: new Uint16Array(buffer(r.positions)) }));
const variables = D.variables;
for (const [name, v] of Object.entries(variables)) v.codes = v.data.map((d) => codes(d, v.bits));
const lossDistance = D.loss_distance ? { ...D.loss_distance, codes: [codes(D.loss_distance.data, 16)],
  width: `${+D.loss_distance.smooth_mm.toPrecision(3)} mm` } : null;
const varNames = Object.keys(variables);
const state = { t: 0, variable: varNames[0] || null, diffA: 0, diffB: Math.min(1, runs.length - 1),
  playing: false, frames: 0, diffMaxAbs: null, diffLimit: 1,
  diffKind: D.difference === 'loss' && lossDistance ? 'loss' : D.difference === 'distance' || !varNames.length ? 'distance' : 'variable' };
let pending = false;  // a frame is requested

// ---------------------------------------------------------------- decoding
const [boxLo, boxHi] = D.box;
const posStep = [0, 1, 2].map((k) => (boxHi[k] - boxLo[k] || 1) / 65534);
function snapshot(run, t) { return Math.min(t, run.n_valid - 1); }
function fillPositions(run, t, out) {
  const base = snapshot(run, t) * V * 3, p = run.pos;
  for (let i = 0; i < V * 3; i += 3) {
    out[i] = boxLo[0] + p[base + i] * posStep[0];
    out[i + 1] = boxLo[1] + p[base + i + 1] * posStep[1];
    out[i + 2] = boxLo[2] + p[base + i + 2] * posStep[2];
  }
}
function distanceAt(a, b, t, out, pa, pb) {  // |x_a - x_b| per vertex of runs a, b at snapshot t (mm)
  fillPositions(runs[a], t, pa); fillPositions(runs[b], t, pb);
  for (let i = 0; i < V; i++) out[i] = Math.hypot(pa[3 * i] - pb[3 * i], pa[3 * i + 1] - pb[3 * i + 1], pa[3 * i + 2] - pb[3 * i + 2]);
}
function valueAt(v, r, t, out) {  // per-vertex values of variable v, run index r, snapshot t -> out (NaN: none)
  const top = (1 << v.bits) - 1, step = (v.hi - v.lo || 1) / (top - 1), c = v.codes[r];
  const base = snapshot(runs[r], t) * V;
  for (let i = 0; i < V; i++) { const q = c[base + i]; out[i] = q === top ? NaN : v.lo + q * step; }
}
function paint(values, lo, hi, lut, out) {
  const span = hi - lo || 1;
  for (let i = 0; i < V; i++) {
    const x = values[i];
    if (Number.isNaN(x)) { out[3 * i] = out[3 * i + 1] = out[3 * i + 2] = 0.35; continue; }
    const k = Math.max(0, Math.min(255, Math.round((x - lo) / span * 255))) * 3;
    out[3 * i] = lut[k]; out[3 * i + 1] = lut[k + 1]; out[3 * i + 2] = lut[k + 2];
  }
}

// ---------------------------------------------------------------- scenes
const renderer = new THREE.WebGLRenderer({ antialias: true });
renderer.setPixelRatio(window.devicePixelRatio || 1);
renderer.setClearColor(0xffffff, 1);
const center = new THREE.Vector3((boxLo[0] + boxHi[0]) / 2, (boxLo[1] + boxHi[1]) / 2, (boxLo[2] + boxHi[2]) / 2);
const radius = 0.5 * Math.hypot(boxHi[0] - boxLo[0], boxHi[1] - boxLo[1], boxHi[2] - boxLo[2]);
const camera = new THREE.PerspectiveCamera(30, 4 / 3, radius * 0.05, radius * 20);
camera.up.set(0, 0, 1);  // superior up
camera.position.copy(center).add(new THREE.Vector3(-radius / Math.sin(Math.PI / 12) * 0.62, 0, 0));  // from the left
camera.lookAt(center);

function makeView(label, sub, isDiff) {
  const cell = document.createElement('div');
  cell.className = 'cell' + (isDiff ? ' diff' : '');
  const head = document.createElement('div');
  head.className = 'label';
  head.innerHTML = '<span class="name"></span> <span class="sub"></span>';
  head.querySelector('.name').textContent = label;
  head.title = label;
  head.querySelector('.sub').textContent = sub;
  const canvas = document.createElement('canvas');
  canvas.className = 'view' + (isDiff ? ' diff' : '');
  cell.append(head, canvas);
  $('views').append(cell);
  const geometry = new THREE.BufferGeometry();
  geometry.setIndex(new THREE.BufferAttribute(faces, 1));
  geometry.setAttribute('position', new THREE.BufferAttribute(new Float32Array(V * 3), 3));
  geometry.setAttribute('color', new THREE.BufferAttribute(new Float32Array(V * 3), 3));
  const material = new THREE.MeshPhongMaterial({ vertexColors: true, shininess: 18, specular: 0x1a1a1a,
    side: THREE.DoubleSide });
  const scene = new THREE.Scene();
  scene.add(new THREE.Mesh(geometry, material));
  scene.add(new THREE.HemisphereLight(0xffffff, 0x707070, 0.7));
  const light = new THREE.DirectionalLight(0xffffff, 2.5);
  scene.add(light, light.target);
  const controls = new OrbitControls(camera, canvas);
  controls.addEventListener('change', requestRender);
  return { cell, head, canvas, ctx: canvas.getContext('2d'), geometry, scene, light, controls,
    scratch: new Float32Array(V), scratch2: new Float32Array(V), xyz: new Float32Array(3 * V) };
}

const views = runs.map((r, i) => makeView(r.label, r.status && r.status !== 'complete' ? `(${r.status})` : '', false));
const diffView = runs.length > 1 || varNames.length ? makeView('difference', '', true) : null;
const allViews = diffView ? [...views, diffView] : views;
for (const v of allViews) { v.controls.target = center; v.controls.update(); }

function updateRun(i) {
  const view = views[i], run = runs[i];
  fillPositions(run, state.t, view.geometry.attributes.position.array);
  view.geometry.attributes.position.needsUpdate = true;
  view.geometry.computeVertexNormals();
  const col = view.geometry.attributes.color.array;
  if (state.variable) {
    const v = variables[state.variable];
    valueAt(v, i, state.t, view.scratch);
    paint(view.scratch, v.range[0], v.range[1], v.signed ? LUT.signed : LUT.unsigned, col);
  } else col.fill(0.7);
  view.geometry.attributes.color.needsUpdate = true;
  const ended = state.t >= run.n_valid ? ` (last snapshot t = ${fmt(D.times[run.n_valid - 1])})` : '';
  view.head.querySelector('.sub').textContent = (run.status && run.status !== 'complete' ? `(${run.status})` : '') + ended;
}

function diffVariable() { return variables[state.variable || varNames[0]] || null; }

function pairDifference(v, t, a, b) {  // a <- A - B (a variable) or |x_A - x_B| (the distance) at snapshot t
  if (state.diffKind === 'distance') { distanceAt(state.diffA, state.diffB, t, a, diffView.xyz, diffView.geometry.attributes.position.array); return; }
  if (state.diffKind === 'loss') {  // given for the pair (target, best fit), in either order; zero for a run and itself
    if (state.diffA === state.diffB) a.fill(0); else valueAt(lossDistance, 0, t, a);
    return;
  }
  valueAt(v, state.diffA, t, a); valueAt(v, state.diffB, t, b);
  for (let i = 0; i < V; i++) a[i] = a[i] - b[i];
}
function pairLimit(v) {  // 99th percentile of |A - B| over every snapshot of the pair (a stable colour range)
  const a = diffView.scratch, b = diffView.scratch2, samples = [];
  let maxAbs = 0;
  for (let t = 0; t < T; t++) {
    pairDifference(v, t, a, b);
    for (let i = 0; i < V; i++) {
      const d = Math.abs(a[i]);
      if (!Number.isNaN(d)) { if (d > maxAbs) maxAbs = d; if (i % 7 === 0) samples.push(d); }
    }
  }
  samples.sort((x, y) => x - y);
  const q = samples.length ? samples[Math.floor(0.99 * (samples.length - 1))] : 0;
  return q > 0 ? q : (maxAbs > 0 ? maxAbs : (v ? (v.hi - v.lo) / 2 : 0) || 1);
}

function updateDiff() {
  if (!diffView) return;
  const v = diffVariable(), a = diffView.scratch, b = diffView.scratch2;
  pairDifference(v, state.t, a, b);
  fillPositions(runs[state.diffA], state.t, diffView.geometry.attributes.position.array);  // after: distanceAt used it
  diffView.geometry.attributes.position.needsUpdate = true;
  diffView.geometry.computeVertexNormals();
  let maxAbs = 0, n = 0;
  for (let i = 0; i < V; i++) { if (!Number.isNaN(a[i])) { n++; maxAbs = Math.max(maxAbs, Math.abs(a[i])); } }
  const distance = state.diffKind !== 'variable';
  paint(a, distance ? 0 : -state.diffLimit, state.diffLimit, distance ? LUT.distance : LUT.difference,
    diffView.geometry.attributes.color.array);
  diffView.geometry.attributes.color.needsUpdate = true;
  state.diffMaxAbs = n ? maxAbs : null;
  const [la, lb] = [runs[state.diffA].label, runs[state.diffB].label];
  const what = state.diffKind === 'loss' ? `smoothed distance (${lossDistance.width}, the loss)` : 'distance';
  diffView.head.querySelector('.name').textContent = distance ? `${what}: ${la} \u2194 ${lb} (on ${la})`
    : `difference: ${la} \u2212 ${lb}`;
  const stat = distance ? `max distance = ${fmt(maxAbs)} mm` : `max |\u0394| = ${fmt(maxAbs)} ${v.units}`;
  diffView.head.querySelector('.sub').textContent = n ? stat : '(no snapshot)';
  $('diff-stat').textContent = n ? `${stat} at t = ${fmt(D.times[state.t])}` : '';
}

// ---------------------------------------------------------------- drawing
function requestRender() { if (!pending) { pending = true; requestAnimationFrame(renderAll); } }
function renderAll() {
  pending = false;
  const w = views[0].canvas.clientWidth, h = Math.round(w * 0.75);
  if (w === 0) return;
  const dpr = window.devicePixelRatio || 1;
  renderer.setSize(w, h, false);
  camera.aspect = w / h;
  camera.updateProjectionMatrix();
  const toLight = new THREE.Vector3().subVectors(camera.position, center);
  const side = new THREE.Vector3().crossVectors(toLight, camera.up).normalize().multiplyScalar(radius * 0.6);
  for (const view of allViews) {
    if (view.canvas.width !== Math.round(w * dpr)) { view.canvas.width = Math.round(w * dpr); view.canvas.height = Math.round(h * dpr); }
    view.canvas.style.height = h + 'px';
    view.light.position.copy(camera.position).add(side).addScaledVector(camera.up, radius * 0.8);
    view.light.target.position.copy(center);
    renderer.render(view.scene, camera);
    view.ctx.drawImage(renderer.domElement, 0, 0, view.canvas.width, view.canvas.height);
  }
  state.frames++;
}

function fmt(x) {
  if (x === null || x === undefined || Number.isNaN(x)) return '\u2013';
  const a = Math.abs(x);
  return a === 0 ? '0' : a >= 1000 ? x.toFixed(0) : a >= 1 ? x.toPrecision(4) : x.toPrecision(3);
}

function colourBar(canvas, lut, lo, hi, title) {
  const dpr = window.devicePixelRatio || 1, w = canvas.clientWidth || 300, h = 34;
  canvas.width = w * dpr; canvas.height = h * dpr;
  const g = canvas.getContext('2d');
  g.setTransform(dpr, 0, 0, dpr, 0, 0);
  g.clearRect(0, 0, w, h);
  const x0 = 8, x1 = w - 8;
  for (let x = x0; x < x1; x++) {
    const k = Math.round((x - x0) / (x1 - x0) * 255) * 3, flat = D.colormaps[lut];
    g.fillStyle = `rgb(${flat[k]},${flat[k + 1]},${flat[k + 2]})`;
    g.fillRect(x, 2, 1, 12);
  }
  g.fillStyle = '#333'; g.font = '11px sans-serif'; g.textBaseline = 'top';
  g.textAlign = 'left'; g.fillText(fmt(lo), x0, 17);
  g.textAlign = 'right'; g.fillText(fmt(hi), x1, 17);
  g.textAlign = 'center'; g.fillText(title, (x0 + x1) / 2, 17);
}

function drawBars() {
  $('bar-main').style.display = state.variable ? '' : 'none';
  if (state.variable) {
    const v = variables[state.variable];
    colourBar($('bar-main'), v.signed ? 'signed' : 'unsigned', v.range[0], v.range[1], `${v.label} (${v.units})`);
  }
  const v = diffVariable();
  if (diffView && state.diffKind !== 'variable') colourBar($('bar-diff'), 'distance', 0, state.diffLimit,
    state.diffKind === 'loss' ? `distance between the surfaces smoothed over ${lossDistance.width} (mm)` : 'distance between the surfaces (mm)');
  else if (diffView) colourBar($('bar-diff'), 'difference', -state.diffLimit, state.diffLimit, `difference of ${v.label} (${v.units})`);
}

function drawCurves() {
  for (const [name, s] of Object.entries(D.scalars)) {
    const canvas = $('curve-' + name);
    if (!canvas) continue;
    const dpr = window.devicePixelRatio || 1, w = canvas.clientWidth || 340, h = canvas.clientHeight || 150;
    canvas.width = w * dpr; canvas.height = h * dpr;
    const g = canvas.getContext('2d');
    g.setTransform(dpr, 0, 0, dpr, 0, 0);
    g.clearRect(0, 0, w, h);
    const all = s.values.flat().filter((x) => x !== null);
    if (!all.length) continue;
    let lo = Math.min(...all), hi = Math.max(...all);
    if (hi - lo < 1e-12 * Math.max(1, Math.abs(hi))) { lo -= 0.5 * Math.abs(lo || 1) * 1e-3; hi += 0.5 * Math.abs(hi || 1) * 1e-3; }
    const pad = (hi - lo) * 0.06; lo -= pad; hi += pad;
    const L = 52, R = 8, Tp = 16, B = 20, t0 = D.times[0], t1 = D.times[T - 1] || 1;
    const X = (t) => L + (t - t0) / ((t1 - t0) || 1) * (w - L - R), Y = (y) => h - B - (y - lo) / (hi - lo) * (h - Tp - B);
    g.strokeStyle = '#bbb'; g.lineWidth = 1; g.strokeRect(L, Tp, w - L - R, h - Tp - B);
    g.fillStyle = '#333'; g.font = '11px sans-serif';
    g.textAlign = 'left'; g.textBaseline = 'top'; g.fillText(`${s.label}${s.units && s.units !== '1' ? ' (' + s.units + ')' : ''}`, L, 1);
    g.textAlign = 'right'; g.textBaseline = 'middle';
    g.fillText(fmt(hi - pad), L - 4, Y(hi - pad)); g.fillText(fmt(lo + pad), L - 4, Y(lo + pad));
    g.textAlign = 'center'; g.textBaseline = 'top';
    g.textAlign = 'left'; g.fillText(fmt(t0), X(t0), h - B + 3);
    g.textAlign = 'right'; g.fillText(fmt(t1), X(t1), h - B + 3);
    g.textAlign = 'center';
    g.fillText(D.time_units, (L + w - R) / 2, h - B + 3);
    s.values.forEach((row, r) => {
      g.strokeStyle = PALETTE[r % PALETTE.length]; g.lineWidth = 1.6; g.beginPath();
      let pen = false;
      row.forEach((y, t) => { if (y === null) { pen = false; return; } pen ? g.lineTo(X(D.times[t]), Y(y)) : g.moveTo(X(D.times[t]), Y(y)); pen = true; });
      g.stroke();
      const y = row[Math.min(state.t, runs[r].n_valid - 1)];
      if (y !== null && state.t < runs[r].n_valid) { g.fillStyle = PALETTE[r % PALETTE.length]; g.beginPath(); g.arc(X(D.times[state.t]), Y(y), 3, 0, 7); g.fill(); }
    });
    g.strokeStyle = '#000'; g.setLineDash([3, 3]); g.beginPath();
    g.moveTo(X(D.times[state.t]), Tp); g.lineTo(X(D.times[state.t]), h - B); g.stroke(); g.setLineDash([]);
  }
}

// ---------------------------------------------------------------- state changes
function setTime(t, fromHash) {
  state.t = Math.max(0, Math.min(T - 1, t | 0));
  $('time').value = String(state.t);
  $('time-label').textContent = `t = ${fmt(D.times[state.t])} ${D.time_units} (${state.t + 1}/${T})`;
  runs.forEach((_, i) => updateRun(i));
  updateDiff();
  drawCurves();
  if (!fromHash) { try { history.replaceState(null, '', '#t=' + D.times[state.t]); } catch (e) { /* about:srcdoc */ } }
  requestRender();
}
function timeFromHash() {
  const m = /(?:^#|&)t=([-+0-9.eE]+)/.exec(location.hash);
  if (!m) return null;
  const want = parseFloat(m[1]);
  let best = 0;
  D.times.forEach((t, i) => { if (Math.abs(t - want) < Math.abs(D.times[best] - want)) best = i; });
  return best;
}
function setVariable(name) {
  state.variable = name;
  if (diffView) state.diffLimit = pairLimit(diffVariable());
  drawBars();
  setTime(state.t, true);
}
function setDiffKind(kind) {
  state.diffKind = kind === 'loss' && lossDistance ? 'loss' : kind === 'distance' || !varNames.length ? 'distance' : 'variable';
  setPair(state.diffA, state.diffB);
}
function setPair(a, b) {
  state.diffA = a; state.diffB = b;
  state.diffLimit = pairLimit(diffVariable());
  drawBars();
  updateDiff();
  requestRender();
}

// ---------------------------------------------------------------- page
function setup() {
  document.title = `${D.title} \u2014 foldframe`;
  $('title').textContent = D.title;
  const notes = [];
  $('info').textContent = `${runs.length} run${runs.length > 1 ? 's' : ''}, ${V.toLocaleString('en')} vertices, ` +
    `${T} snapshots, t = ${fmt(D.times[0])}..${fmt(D.times[T - 1])} ${D.time_units}. Drag to rotate (one camera for every view), scroll to zoom.`;
  if (D.decimated) notes.push(`Meshes decimated for viewing: ${D.n_vertices_original.toLocaleString('en')} \u2192 ${V.toLocaleString('en')} vertices (vertex clustering; limit ${D.max_vertices.toLocaleString('en')}).`);
  if (D.skipped_runs.length) notes.push(`Not shown (no snapshot): ${D.skipped_runs.join(', ')}.`);
  $('note').textContent = notes.join(' ');
  const slider = $('time');
  slider.max = String(T - 1);
  slider.addEventListener('input', () => setTime(parseInt(slider.value, 10)));
  const play = $('play');
  let timer = null;
  play.addEventListener('click', () => {
    state.playing = !state.playing;
    play.textContent = state.playing ? 'Pause' : 'Play';
    if (state.playing) timer = setInterval(() => setTime((state.t + 1) % T), 400);
    else clearInterval(timer);
  });
  const sel = $('variable');
  for (const name of varNames) sel.add(new Option(`${variables[name].label} (${variables[name].units})`, name));
  sel.add(new Option('nothing (the shape alone)', ''));
  sel.addEventListener('change', () => setVariable(sel.value));
  for (const id of ['diff-a', 'diff-b']) {
    const s = $(id);
    runs.forEach((r, i) => s.add(new Option(r.label, String(i))));
    s.addEventListener('change', () => setPair(parseInt($('diff-a').value, 10), parseInt($('diff-b').value, 10)));
  }
  $('diff-a').value = String(state.diffA); $('diff-b').value = String(state.diffB);
  const kind = $('diff-kind');
  if (varNames.length) kind.add(new Option('the colour variable', 'variable'));
  kind.add(new Option('the surfaces\u2019 distance (mm)', 'distance'));
  if (lossDistance) kind.add(new Option(`the distance smoothed over ${lossDistance.width} (the loss)`, 'loss'));
  kind.value = state.diffKind;
  kind.addEventListener('change', () => setDiffKind(kind.value));
  if (!diffView) $('diff-controls').style.display = 'none';
  const cols = D.fit || allViews.length <= 2 ? allViews.length : allViews.length <= 4 ? 2 : allViews.length <= 9 ? 3 : 4;
  $('views').style.gridTemplateColumns = `repeat(${cols}, minmax(0, 1fr))`;
  const curves = $('curves');
  for (const name of Object.keys(D.scalars).slice(0, 3)) {
    const c = document.createElement('canvas'); c.className = 'curve'; c.id = 'curve-' + name; curves.append(c);
  }
  $('legend').innerHTML = '';
  runs.forEach((r, i) => {
    const s = document.createElement('span'); const mark = document.createElement('i');
    mark.style.background = PALETTE[i % PALETTE.length]; s.append(mark, document.createTextNode(r.label)); $('legend').append(s);
  });
  if (D.claims.length) {
    const n = D.claims.filter((c) => c.supported).length;
    $('claims-title').textContent = `Claims: ${n} of ${D.claims.length} supported`;
    for (const c of D.claims) {
      const div = document.createElement('div'); div.className = 'claim';
      const badge = document.createElement('span'); badge.className = 'verdict ' + (c.supported ? 'yes' : 'no');
      badge.textContent = c.supported ? 'SUPPORTED' : 'NOT SUPPORTED';
      const pre = document.createElement('pre'); pre.textContent = c.lines.join('\n');
      div.append(badge, document.createTextNode(' ' + c.description), pre); $('claims').append(div);
    }
  } else $('claims-box').style.display = 'none';
  const fitPanel = D.fit ? drawFitPanel(D.fit, fmt) : null;
  window.addEventListener('resize', () => { drawBars(); drawCurves(); if (fitPanel) fitPanel.redraw(); requestRender(); });
  window.addEventListener('hashchange', () => { const t = timeFromHash(); if (t !== null && t !== state.t) setTime(t, true); });
  if (diffView) state.diffLimit = pairLimit(diffVariable());
  drawBars();
  const t = timeFromHash();
  setTime(t === null ? 0 : t, t !== null);
}

window.foldframeView = {
  state, runs: runs.map((r) => r.label), times: D.times, setTime, setVariable, setPair, setDiffKind,
  get frames() { return state.frames; }, get diffMaxAbs() { return state.diffMaxAbs; },
};
try { setup(); } catch (e) { $('error').textContent = 'foldframe view: ' + e; throw e; }
