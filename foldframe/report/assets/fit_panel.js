// foldframe results page: the fit panel (a fit's page only, foldframe/report/fit_view.py).
// The loss of every evaluation in order (log scale, by phase; a failed run as a cross at the top), the
// best so far, the best evaluation ringed, the persistence baseline and the seed-noise band above the
// best loss; then the free parameters (bounds, start, best +- uncertainty) and the fit's verdict.
const PHASES = { search: '#1f77b4', curvature: '#ff7f0e', noise: '#2ca02c' };
const $ = (id) => document.getElementById(id);

function drawLoss(F, fmt) {
  const canvas = $('fit-loss'), dpr = window.devicePixelRatio || 1;
  const w = canvas.clientWidth || 340, h = canvas.clientHeight || 210;
  canvas.width = w * dpr; canvas.height = h * dpr;
  const g = canvas.getContext('2d');
  g.setTransform(dpr, 0, 0, dpr, 0, 0);
  g.clearRect(0, 0, w, h);
  const E = F.evaluations, losses = E.map((e) => e.loss).filter((x) => x !== null && x > 0);
  for (const x of [F.baseline_loss, F.best_loss]) if (x !== null && x > 0) losses.push(x);
  if (!E.length || !losses.length) return;
  const lo = Math.log10(Math.min(...losses)) - 0.1, hi = Math.log10(Math.max(...losses)) + 0.25;
  const L = 46, R = 8, Tp = 8, B = 30, n = E.length;
  const X = (k) => L + (n > 1 ? (k - 1) / (n - 1) : 0.5) * (w - L - R);
  const Y = (y) => h - B - (Math.log10(y) - lo) / (hi - lo) * (h - Tp - B);
  g.strokeStyle = '#bbb'; g.lineWidth = 1; g.strokeRect(L, Tp, w - L - R, h - Tp - B);
  g.font = '11px sans-serif'; g.fillStyle = '#333';
  g.textAlign = 'right'; g.textBaseline = 'middle';
  const decades = Math.floor(hi) - Math.ceil(lo) + 1;  // fewer than two: label 2 and 5 of each decade too
  for (let p = Math.floor(lo); p <= Math.ceil(hi); p++) {
    for (const m of decades >= 2 ? [1] : [1, 2, 5]) {
      const v = m * 10 ** p;
      if (Math.log10(v) < lo || Math.log10(v) > hi) continue;
      const y = Y(v);
      g.fillText(m === 1 && (p < -3 || p > 4) ? `1e${p}` : String(+v.toPrecision(3)), L - 4, y);
      g.strokeStyle = '#eee'; g.beginPath(); g.moveTo(L + 1, y); g.lineTo(w - R - 1, y); g.stroke();
    }
  }
  g.textAlign = 'center'; g.textBaseline = 'top';
  g.fillText('1', X(1), h - B + 3); g.fillText(String(n), X(n), h - B + 3);
  g.fillText('evaluation', (L + w - R) / 2, h - B + 14);
  g.save(); g.translate(10, (Tp + h - B) / 2); g.rotate(-Math.PI / 2); g.fillText('loss', 0, -8); g.restore();
  if (F.best_loss !== null && F.loss_noise !== null) {  // the seed noise above the best loss
    g.fillStyle = 'rgba(0,0,0,0.09)';
    const top = Y(F.best_loss + F.loss_noise), bottom = Y(F.best_loss);
    g.fillRect(L + 1, top, w - L - R - 2, Math.max(1, bottom - top));
  }
  if (F.baseline_loss !== null) {
    g.strokeStyle = '#d62728'; g.setLineDash([5, 3]); g.beginPath();
    g.moveTo(L, Y(F.baseline_loss)); g.lineTo(w - R, Y(F.baseline_loss)); g.stroke(); g.setLineDash([]);
  }
  g.strokeStyle = '#000'; g.lineWidth = 1.2; g.beginPath();  // the best so far (of the search), a step line
  let best = null;
  for (const e of E) {
    if (e.phase !== 'search' || e.loss === null || (best !== null && e.loss >= best)) continue;
    if (best === null) g.moveTo(X(e.n), Y(e.loss));
    else { g.lineTo(X(e.n), Y(best)); g.lineTo(X(e.n), Y(e.loss)); }
    best = e.loss;
  }
  if (best !== null) g.lineTo(X(n), Y(best));
  g.stroke();
  for (const e of E) {
    const x = X(e.n);
    g.strokeStyle = g.fillStyle = e.loss === null ? '#555' : PHASES[e.phase] || '#7f7f7f';
    if (e.loss === null) {  // failed: a cross at the top
      g.lineWidth = 1.5; g.beginPath(); g.moveTo(x - 3, Tp + 2); g.lineTo(x + 3, Tp + 8);
      g.moveTo(x + 3, Tp + 2); g.lineTo(x - 3, Tp + 8); g.stroke();
      continue;
    }
    g.beginPath(); g.arc(x, Y(e.loss), 2.8, 0, 7); g.fill();
  }
  const star = E.find((e) => e.n === F.best_n);
  if (star && star.loss !== null) {
    g.strokeStyle = '#000'; g.lineWidth = 1.5; g.beginPath(); g.arc(X(star.n), Y(star.loss), 6, 0, 7); g.stroke();
  }
}

function legend() {
  const items = [...Object.entries(PHASES).map(([k, c]) => [`<i style="background:${c};border-radius:50%;height:7px;width:7px"></i>`, k]),
    ['<i style="background:#000"></i>', 'best so far'], ['<i style="border:1.5px solid #000;border-radius:50%;background:none;height:7px;width:7px"></i>', 'best'],
    ['<i style="background:#d62728"></i>', 'persistence baseline'], ['<i style="background:rgba(0,0,0,0.15);height:8px"></i>', 'best + seed noise'],
    ['<b>\u00d7</b>', 'failed run']];
  $('fit-legend').innerHTML = items.map(([mark, text]) => `<span>${mark}${text}</span>`).join('');
}

function table(F, fmt) {
  const t = $('fit-params');
  t.innerHTML = '<thead><tr><th>parameter</th><th>bounds</th><th>start</th><th>best \u00b1 uncertainty</th></tr></thead>';
  const body = document.createElement('tbody');
  for (const r of F.rows) {
    const tr = document.createElement('tr');
    const pm = r.uncertainty === null || r.uncertainty === undefined ? ''
      : ` \u00b1 ${fmt(r.uncertainty)}` + (r.best ? ` (${(100 * r.uncertainty / Math.abs(r.best)).toFixed(0)}%)` : '');
    for (const text of [r.name, `${fmt(r.low)}\u2013${fmt(r.high)}`, fmt(r.start), r.best === null ? '\u2013' : r.best.toPrecision(4) + pm]) {
      const td = document.createElement('td'); td.textContent = text; tr.append(td);
    }
    tr.firstChild.title = r.path;
    body.append(tr);
  }
  t.append(body);
}

function summary(F, fmt) {
  const lines = [];
  if (F.best_loss !== null) lines.push(`best loss ${fmt(F.best_loss)} (evaluation ${F.best_n}), seed noise ${fmt(F.loss_noise)}`);
  if (F.baseline_loss !== null) lines.push(`persistence baseline ${fmt(F.baseline_loss)} (the unfolded start)`);
  const verdict = F.credited === true ? 'credited: below the baseline by more than the seed noise'
    : F.credited === false ? 'NOT credited: not below the baseline by more than the seed noise' : 'not finished';
  lines.push(verdict);
  lines.push(`${F.evaluations.length} evaluations, ${F.n_runs ?? '\u2013'} runs (${F.runs_ran ?? '\u2013'} run by this fit); ${F.stopped}`);
  if (F.uncertainty_note) lines.push(`uncertainty: ${F.uncertainty_note}`);
  $('fit-summary').innerHTML = '';
  for (const text of lines) {
    const div = document.createElement('div'); div.textContent = text;
    if (text === verdict) div.className = F.credited ? 'verdict-yes' : 'verdict-no';
    $('fit-summary').append(div);
  }
}

export function drawFitPanel(F, fmt) {
  $('fit-box').hidden = false;
  $('fit-title').textContent = `Fit ${F.name}: loss over evaluations`;
  legend();
  table(F, fmt);
  summary(F, fmt);
  drawLoss(F, fmt);
  return { redraw: () => drawLoss(F, fmt) };
}
