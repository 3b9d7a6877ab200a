// The Edit view's steps lane (annotator/lane.py has the protocol): the dance's steps on the beat grid, edited in the
// browser at once; every edit goes to the server in the background, in order, and a refused one is undone here.

const NIL = 'NIL';
const LANE_PX = {draft: 40, steps: 46, ruler: 24};
const EDGE_PX = 6;  // a press this close to a step's right end drags its length
const DRAG_PX = 4;  // a press that moves less than this is a click

// -- the edits, as dataset/editing.py applies them (tests/annotator/test_lane_js.py holds the two to the same) ------

export class EditError extends Error {}

export function starts(steps) {
  const out = []; let b = 0;
  for (const [, n] of steps) { out.push(b); b += n; }
  return out;
}

export function total(steps) { return steps.reduce((a, [, n]) => a + n, 0); }

function stepAt(steps, beat) {  // the index of the step at dance beat ``beat``, or null outside the dance
  let b = 0;
  for (let i = 0; i < steps.length; i++) { if (beat >= b && beat < b + steps[i][1]) return i; b += steps[i][1]; }
  return null;
}

function startingAt(steps, beat) {  // the step whose first beat is ``beat`` (steps.length at the end), else null
  if (beat === total(steps)) return steps.length;
  const i = starts(steps).indexOf(beat);
  return i < 0 ? null : i;
}

function checkSpec(cau, n) {
  if (!cau) throw new EditError('a step needs a CAU');
  if (!(n >= 1)) throw new EditError(`${cau} would last ${n} beats; every step lasts at least 1 beat`);
  if (cau === NIL && n !== 1) throw new EditError('NIL is a wait of exactly one beat');
  return [cau, n];
}

function runAt(steps, beat, run) {
  const k = startingAt(steps, beat);
  const ok = k !== null && run.length > 0 && run.every(([c, n], j) => steps[k + j] && steps[k + j][0] === c
    && steps[k + j][1] === n);
  if (!ok) throw new EditError(`${run.map(s => s[0]).join(', ')} at beat ${beat} is no longer there`);
  return k;
}

// The step list after a lane edit (kinds place, nil, delete, move, resize); throws EditError when it does not apply.
export function applyOp(steps, op) {
  const s = steps.slice();
  if (op.kind === 'place') {
    const nw = checkSpec(op.cau, op.n);
    if (op.beat < 0) throw new EditError('dance beats count from 0');
    const t = total(s);
    if (op.beat >= t) return s.concat(Array(op.beat - t).fill([NIL, 1]), [nw]);
    const k = stepAt(s, op.beat);
    let j = k, covered = 0;
    while (j < s.length && s[j][0] === NIL && covered < nw[1]) { covered += s[j][1]; j++; }
    if (covered === nw[1]) return s.slice(0, k).concat([nw], s.slice(j));
    return s.slice(0, k).concat([nw], s.slice(k));
  }
  if (op.kind === 'nil') {
    const k = op.beat >= total(s) ? s.length : stepAt(s, op.beat);
    return s.slice(0, k).concat([[NIL, 1]], s.slice(k));
  }
  if (op.kind === 'delete') {
    const k = runAt(s, op.beat, op.steps);
    return s.slice(0, k).concat(s.slice(k + op.steps.length));
  }
  if (op.kind === 'move') {
    const k = runAt(s, op.beat, op.steps), e = k + op.steps.length, to = startingAt(s, op.to_beat);
    if (to === null) throw new EditError(`no step starts at beat ${op.to_beat}`);
    if (k <= to && to <= e) throw new EditError('the steps would stay where they are');
    const run = s.slice(k, e), rest = s.slice(0, k).concat(s.slice(e));
    const at = to < k ? to : to - (e - k);
    return rest.slice(0, at).concat(run, rest.slice(at));
  }
  if (op.kind === 'resize') {
    const k = runAt(s, op.beat, [[op.cau, op.n]]);
    return s.slice(0, k).concat([checkSpec(op.cau, op.to_n)], s.slice(k + 1));
  }
  throw new EditError(`unknown edit ${op.kind}`);
}

// The history {states, cursor} after an edit, undo or redo (session.History's rules: an edit drops the redo states).
export function applyHist(h, op) {
  if (op.kind === 'undo') {
    if (h.cursor <= 0) throw new EditError('nothing to undo');
    return {...h, cursor: h.cursor - 1};
  }
  if (op.kind === 'redo') {
    if (h.cursor >= h.states.length - 1) throw new EditError('nothing to redo');
    return {...h, cursor: h.cursor + 1};
  }
  const nw = applyOp(h.states[h.cursor], op);
  return {...h, states: h.states.slice(0, h.cursor + 1).concat([nw]), cursor: h.cursor + 1};
}

// Where the beat cursor goes after an edit (session.do's rules): after a placed step, after an inserted wait.
export function cursorAfter(steps, op, cursor) {
  if (op.kind === 'place') {
    if (op.beat >= total(steps)) return op.beat + op.n;
    return starts(steps)[stepAt(steps, op.beat)] + op.n;
  }
  if (op.kind === 'nil') {
    const k = op.beat >= total(steps) ? steps.length : stepAt(steps, op.beat);
    return (k < steps.length ? starts(steps)[k] : total(steps)) + 1;
  }
  return cursor;
}

// -- the lane ---------------------------------------------------------------------------------------------------

function el(tag, cls, parent) {
  const e = document.createElement(tag);
  if (cls) e.className = cls;
  if (parent) parent.appendChild(e);
  return e;
}

function musicChart(meta) {
  return [...document.querySelectorAll('.js-plotly-plot')]
    .filter(g => g.layout && g.layout.meta === meta && g.isConnected && g._fullLayout).pop() || null;
}

class Lane {
  constructor(root) {
    this.root = root;
    this.box = el('div', 'lane', null);
    root.appendChild(this.box);
    this.head = el('div', 'lane-head', this.box);
    this.plot = el('div', 'lane-plot', this.box);
    this.ticks = el('div', 'lane-layer', this.plot);  // the ruler and row labels: drawn again only when the view moves
    this.layer = el('div', 'lane-layer', this.plot);
    this.cursorLine = el('div', 'lane-cursor', this.plot);
    this.playhead = el('div', 'lane-playhead', this.plot);
    this.ghost = el('div', 'lane-ghost', this.plot);
    this.band = el('div', 'lane-band', this.plot);
    this.note = el('div', 'lane-note', this.box);
    this.cid = null;
    this.queue = [];
    this.seq = 0;
    this.refusedSeen = 0;
    this.view = null;
    this.drag = null;
    this.flashText = '';
    this.flashUntil = 0;
    this.timings = [];  // [seq, sent at, acknowledged at] of the last edits, read by benchmarks/bench_annotator.py
    this.paints = [];  // from a key or a press to the frame that shows what it did [ms] (the same)
    this.plot.addEventListener('pointerdown', ev => this.down(ev));
    this.plot.addEventListener('pointermove', ev => this.move(ev));
    this.plot.addEventListener('pointerup', ev => this.up(ev));
    this.plot.addEventListener('wheel', ev => this.wheel(ev), {passive: false});
    this.plot.addEventListener('dblclick', () => this.setView(this.whole(), true));
    this.tick = this.tick.bind(this);
    requestAnimationFrame(this.tick);
    window.__choreoLane = this;
    if (!window.__choreoLaneKeysOn) {
      // Installed once per tab, in the capture phase: the lane's keys are taken before the page's key map
      // (player.KEYS_JS, which presses the Edit buttons) sees them; the other keys go on to it.
      window.__choreoLaneKeysOn = true;
      document.addEventListener('keydown', ev => {
        const L = window.__choreoLane, t = ev.composedPath ? ev.composedPath()[0] : ev.target;
        if (!L || !L.box.isConnected || !L.d) return;
        if (t && (t.tagName === 'INPUT' || t.tagName === 'TEXTAREA' || t.tagName === 'SELECT' || t.isContentEditable)) {
          return;
        }
        if (L.key(ev)) { ev.preventDefault(); ev.stopImmediatePropagation(); }
      }, true);
    }
  }

  // -- data from the server ------------------------------------------------------------------------------------

  render(data, setStateValue) {
    this.setStateValue = setStateValue;
    if (data.cid !== this.cid) {  // another dance: nothing of the last one's carries over
      this.cid = data.cid;
      this.sid = data.cid + ':' + Math.random().toString(36).slice(2, 10);
      this.queue = []; this.seq = 0; this.refusedSeen = 0; this.sel = null; this.draftFirst = undefined;
      this.view = (window.__choreoLaneViews || {})[data.cid] || null;
      this.lastCursor = undefined;
    }
    const was = this.d && JSON.stringify(this.d.steps);
    // A note about an edit held for a question goes once the dance changes (the answer was yes).
    if (was !== undefined && was !== JSON.stringify(data.steps) && (!this.flashBad || this.flashHeld)) {
      this.flashUntil = 0;
    }
    this.d = data;
    const ack = data.ack && data.ack.sid === this.sid ? data.ack : {seq: 0, refused: null};
    const now = performance.now();
    for (const q of this.queue) if (q.seq <= ack.seq) this.timings.push([q.seq, q.sent, now]);
    this.timings = this.timings.slice(-200);
    this.queue = this.queue.filter(q => q.seq > ack.seq);
    if (ack.refused && ack.refused.seq > this.refusedSeen) {
      this.refusedSeen = ack.refused.seq;
      this.flash('Not done: ' + ack.refused.reason, true);
      this.flashHeld = / Answer below\.$/.test(ack.refused.reason);  // held for a question: gone once answered
    }
    // The server's dance, with the edits it has not acknowledged yet replayed on it.
    let h = {states: data.hist.states.map(s => s.map(x => x.slice())), cursor: data.hist.cursor};
    let cursor = data.cursor;
    const kept = [];
    for (const q of this.queue) {
      try {
        const before = h.states[h.cursor];
        h = applyHist(h, q.op);
        cursor = cursorAfter(before, q.op, cursor);
        kept.push(q);
      } catch (err) { /* the server will refuse it too, and say why */ }
    }
    this.h = h;
    if (!this.queue.length || this.cursor === undefined) this.cursor = cursor;
    if (!this.queue.length) this.sel = data.sel && data.sel[1] < this.steps().length ? data.sel : this.sel;
    if (this.sel && this.sel[1] >= this.steps().length) this.sel = null;
    if (!this.view) this.view = this.musicSpan() || this.whole();
    if (this.cursor !== this.lastCursor) {  // the cursor moved (here, or on the server: a suggestion, a button)
      this.lastCursor = this.cursor;
      this.show(this.beatTime(this.cursor), 0.25);
    }
    const first = data.draft && data.draft.length ? data.draft[0][1] : null;
    if (first !== this.draftFirst) {  // a model draft appeared (or changed): its first step comes into view
      this.draftFirst = first;
      if (first !== null) this.show(this.beatTime(first), 0.1);
    }
    this.draw();
  }

  steps() { return this.h.states[this.h.cursor]; }

  beatTime(b) {
    const t = this.d.beats;
    if (b < t.length) return t[Math.max(0, b)];
    const p = t[t.length - 1] - t[t.length - 2];
    return t[t.length - 1] + p * (b - t.length + 1);
  }

  nearestBeat(time) {  // the dance beat whose mark is nearest to ``time`` [s]
    const t = this.d.beats;
    let lo = 0, hi = t.length - 1;
    while (lo < hi) { const m = (lo + hi) >> 1; if (t[m] < time) lo = m + 1; else hi = m; }
    return lo > 0 && Math.abs(t[lo - 1] - time) <= Math.abs(t[lo] - time) ? lo - 1 : lo;
  }

  whole() {  // the whole dance, from its first beat to past its end (or the cursor)
    const t = this.d.beats, end = Math.max(total(this.steps()), this.cursor || 0) + 4;
    return [t[0] - 0.5, this.beatTime(end)];
  }

  // -- the view: the same time span as the music chart ------------------------------------------------------

  geometry() {
    const w = this.plot.clientWidth;
    const m = musicChart(this.d.music_meta);
    if (m && m._fullLayout.xaxis && m._fullLayout.xaxis._length) {
      const xa = m._fullLayout.xaxis, r = m.getBoundingClientRect(), me = this.plot.getBoundingClientRect();
      return {off: r.left + xa._offset - me.left, len: xa._length};
    }
    return {off: 60, len: Math.max(50, w - 90)};
  }

  x(t) { const g = this.g, [a, b] = this.view; return g.off + (t - a) / (b - a) * g.len; }
  t(px) { const g = this.g, [a, b] = this.view; return a + (px - g.off) / g.len * (b - a); }

  musicSpan() {
    const m = musicChart(this.d.music_meta);
    const r = m && m._fullLayout.xaxis && m._fullLayout.xaxis.range;
    return r ? r.map(Number) : null;
  }

  setView(r, toMusic) {
    if (!r || !(r[1] > r[0])) return;
    this.view = [r[0], r[1]];
    (window.__choreoLaneViews = window.__choreoLaneViews || {})[this.cid] = this.view;
    if (toMusic) this.pushSpan();
    this.draw();
  }

  pushSpan() {  // the music chart shows the lane's span (through its hidden button: see twin_charts.ZOOM_BUTTON)
    const m = musicChart(this.d.music_meta), r = this.view;
    if (!m) return;
    const cur = this.musicSpan();
    if (cur && Math.abs(cur[0] - r[0]) < 1e-6 && Math.abs(cur[1] - r[1]) < 1e-6) return;
    const menu = m._fullLayout.updatemenus && m._fullLayout.updatemenus[0];
    const b = m.querySelector('.updatemenu-button');
    if (!menu || !b) return;
    menu.buttons[0].args = [{'xaxis.range': [r[0], r[1]]}];
    b.dispatchEvent(new MouseEvent('click', {bubbles: true}));
  }

  follow() {  // the music chart's zoom and scroll move the lane (attached to each chart the page draws)
    const m = musicChart(this.d && this.d.music_meta);
    if (!m || m.__choreoLaneOn) return;
    m.__choreoLaneOn = true;
    m.on('plotly_relayout', () => {
      const r = this.musicSpan();
      if (r && (!this.view || Math.abs(r[0] - this.view[0]) > 1e-6 || Math.abs(r[1] - this.view[1]) > 1e-6)) {
        this.setView(r, false);
      }
    });
  }

  // Show time x [s] when it is outside the span shown: the span moves, its width kept, x ``lead`` of the way in.
  show(x, lead) {
    const r = this.view;
    if (!r || (x >= r[0] && x <= r[1])) return;
    const w = r[1] - r[0];
    this.setView([x - lead * w, x + (1 - lead) * w], true);
  }

  tick() {  // the playhead while the page's audio plays (a page of music turns when it leaves the view, as in ELAN)
    if (!this.box.isConnected) return;
    this.follow();
    const a = document.querySelector('audio');
    if (this.d && a && !a.paused) {
      this.show(a.currentTime, 0.02);
      this.playhead.style.display = 'block';
      this.playhead.style.left = this.x(a.currentTime) + 'px';
    } else {
      this.playhead.style.display = 'none';
    }
    if (this.flashUntil && performance.now() > this.flashUntil) { this.flashUntil = 0; this.drawNote(); }
    requestAnimationFrame(this.tick);
  }

  // -- drawing ---------------------------------------------------------------------------------------------------

  rows() {
    const r = [];
    if (this.d.draft) r.push('draft');
    r.push('steps', 'ruler');
    let y = 0;
    const out = {};
    for (const k of r) { out[k] = [y, LANE_PX[k]]; y += LANE_PX[k]; }
    out.height = y;
    return out;
  }

  draw() {
    if (!this.d) return;
    if (this.inputAt !== undefined) {  // input to the frame that shows its result [ms], read by bench_annotator.py
      const at = this.inputAt;
      this.inputAt = undefined;
      requestAnimationFrame(() => { this.paints.push(performance.now() - at); this.paints = this.paints.slice(-200); });
    }
    this.g = this.geometry();
    const rows = this.rows(), steps = this.steps(), st = starts(steps), [a, b] = this.view;
    this.plot.style.height = rows.height + 'px';
    const parts = [];
    const bar = (row, x0, x1, cls, label, title, attrs) => {
      const l = Math.max(this.x(x0), this.g.off - 2), r = Math.min(this.x(x1), this.g.off + this.g.len + 2);
      if (r <= l) return;
      parts.push(`<div class="${cls}" ${attrs || ''} style="left:${l}px;width:${Math.max(1, r - l - 1)}px;`
        + `top:${rows[row][0] + 3}px;height:${rows[row][1] - 6}px" title="${esc(title)}">${esc(label)}</div>`);
    };
    const sel = this.sel;
    steps.forEach(([cau, n], i) => {
      const t0 = this.beatTime(st[i]), t1 = this.beatTime(st[i] + n);
      if (t1 < a || t0 > b) return;
      const warn = (this.d.warn || {})[String(i)];
      const cls = 'step' + (cau === NIL ? ' nil' : i % 2 ? ' odd' : '') + (sel && i >= sel[0] && i <= sel[1]
        ? ' sel' : '') + (warn && this.h.cursor === this.d.hist.cursor && !this.queue.length ? ' warn' : '');
      const title = `${cau}: step ${i}, dance beats ${st[i]}-${st[i] + n - 1} (${n} beat${n === 1 ? '' : 's'}), `
        + `${t0.toFixed(2)}-${t1.toFixed(2)} s` + (warn ? '\n' + warn.join('\n') : '');
      bar('steps', t0, t1, cls, cau === NIL ? '' : cau, title, `data-i="${i}"`);
    });
    if (this.d.draft) {
      for (const [cau, b0, n] of this.d.draft) {
        bar('draft', this.beatTime(b0), this.beatTime(b0 + n), 'draft', cau,
          `model draft: ${cau} at dance beat ${b0} (${n} beats)`);
      }
    }
    // The blocks are written again only when they changed (a cursor move, a render with the same dance, leave them).
    const html = parts.join('');
    if (html !== this.layerHtml) { this.layerHtml = html; this.layer.innerHTML = html; }
    this.drawTicks(rows, a, b);
    const cx = this.x(this.beatTime(this.cursor));
    this.cursorLine.style.display = cx >= this.g.off - 1 && cx <= this.g.off + this.g.len + 1 ? 'block' : 'none';
    this.cursorLine.style.left = cx + 'px';
    this.cursorLine.title = `beat cursor: dance beat ${this.cursor}`;
    this.drawNote();
  }

  drawTicks(rows, a, b) {
    const key = [a, b, this.g.off, this.g.len, this.d.axis, rows.height, this.d.beats.length, this.d.beats[0]].join();
    if (key === this.ticksKey) return;
    this.ticksKey = key;
    const parts = [];
    // The beat marks: every beat while they are at least 4 px apart, else the downbeats only.
    const t = this.d.beats, down = this.d.down;
    const i0 = Math.max(0, this.nearestBeat(a) - 1), i1 = Math.min(t.length - 1, this.nearestBeat(b) + 1);
    const every = (this.x(t[Math.min(i0 + 1, t.length - 1)]) - this.x(t[i0])) >= 4;
    const [ry, rh] = rows.ruler;
    for (let i = i0; i <= i1; i++) {
      if (!every && !down[i]) continue;
      const x = this.x(t[i]);
      if (x < this.g.off - 1 || x > this.g.off + this.g.len + 1) continue;
      parts.push(`<div class="tick${down[i] ? ' down' : ''}" style="left:${x}px;top:${ry}px;height:${down[i] ? 10 : 6}px"`
        + ` title="dance beat ${i}, ${t[i].toFixed(2)} s"></div>`);
      if (down[i]) {
        const label = this.d.axis === 'bars' ? String(this.d.bar_of[i]) : this.d.axis === 'dance beats' ? String(i)
          : t[i].toFixed(1);
        parts.push(`<div class="tick-label" style="left:${x + 2}px;top:${ry + 9}px">${label}</div>`);
      }
    }
    for (const k of ['draft', 'steps', 'ruler']) {
      if (!rows[k]) continue;
      const [y, hgt] = rows[k];
      parts.push(`<div class="row-label" style="top:${y + hgt / 2 - 8}px;width:${Math.max(0, this.g.off - 6)}px">`
        + `${k === 'ruler' ? (this.d.axis === 'seconds' ? 's' : this.d.axis === 'bars' ? 'bar' : 'beat') : k}</div>`);
    }
    this.ticks.innerHTML = parts.join('');
  }

  drawNote() {
    const n = this.queue.length, d = this.d;
    const steps = this.steps(), beats = total(steps);
    this.head.textContent = `${steps.length} steps, ${beats} beats - cursor at dance beat ${this.cursor}`
      + (this.sel ? ` - selected step${this.sel[0] === this.sel[1] ? ' ' + this.sel[0] : 's ' + this.sel[0] + '-'
      + this.sel[1]}` : '') + (d.places && d.cau ? ` - a click places ${d.cau}` : '');
    const live = this.flashUntil && performance.now() < this.flashUntil;
    this.note.className = 'lane-note' + (live && this.flashBad ? ' bad' : '');
    this.note.textContent = live ? this.flashText : !d.can ? d.why : n ? `sending ${n} edit${n === 1 ? '' : 's'}...`
      : 'Click a beat to put the cursor there (or place, with click places on); click a step to select it, drag it '
        + 'to move it, drag its right end to change its beats; drag across the lane to select steps; wheel: zoom, '
        + 'Shift+wheel: scroll.';
  }

  flash(text, bad) {
    this.flashText = text; this.flashBad = bad; this.flashHeld = false; this.flashUntil = performance.now() + 6000;
  }

  // -- editing ---------------------------------------------------------------------------------------------------

  send() {
    if (!this.setStateValue) return;
    // ``moved``: the person put the cursor where it is (a click, a key, a selection) since the last edit; after an
    // edit the server's cursor rule decides (the browser cannot know where an undo puts it).
    this.setStateValue('lane', {sid: this.sid, edits: this.queue.map(q => ({seq: q.seq, rev: q.rev, op: q.op})),
      cursor: this.cursor, moved: !!this.cursorMoved, sel: this.sel});
  }

  edit(op) {
    if (!this.d.can) { this.flash(this.d.why, true); this.drawNote(); return false; }
    const before = this.steps();
    try {
      this.h = applyHist(this.h, op);
    } catch (err) {
      this.flash('Not done: ' + err.message, true); this.drawNote(); return false;
    }
    this.cursor = cursorAfter(before, op, this.cursor);
    this.cursorMoved = false;
    if (op.kind !== 'move' && op.kind !== 'resize') this.sel = null;
    this.queue.push({seq: ++this.seq, rev: this.d.rev, op, sent: performance.now()});
    this.send();
    this.draw();
    if (op.kind === 'place' || op.kind === 'nil') this.show(this.beatTime(this.cursor), 0.25);
    return true;
  }

  setCursor(b) {
    this.cursor = Math.max(0, b);
    this.cursorMoved = true;
    this.sel = null;
    this.send();
    this.draw();
    this.show(this.beatTime(this.cursor), 0.25);
  }

  select(lo, hi) {
    const st = starts(this.steps());
    this.sel = [Math.min(lo, hi), Math.max(lo, hi)];
    this.cursor = st[this.sel[0]];
    this.cursorMoved = true;
    this.send();
    this.draw();
  }

  run() {  // the selected steps as [first beat, [[cau, n], ...]], or null
    if (!this.sel) return null;
    const s = this.steps(), st = starts(s);
    return [st[this.sel[0]], s.slice(this.sel[0], this.sel[1] + 1).map(x => x.slice())];
  }

  key(ev) {  // true: the lane did it (and the page's key map does not see the key)
    this.inputAt = ev.timeStamp;
    const k = ev.key, mod = ev.ctrlKey || ev.metaKey;
    if (mod && (k === 'z' || k === 'Z')) return this.edit({kind: ev.shiftKey ? 'redo' : 'undo'}) || true;
    if (mod && (k === 'y' || k === 'Y')) return this.edit({kind: 'redo'}) || true;
    if (mod) return false;
    if (k === 'ArrowRight' || k === 'ArrowLeft') {
      this.setCursor(this.cursor + (k === 'ArrowRight' ? 1 : -1) * (ev.shiftKey ? 4 : 1)); return true;
    }
    if (k === 'p' || k === 'Enter') {
      if (!this.d.cau) { this.flash('choose a CAU in the palette first', true); this.drawNote(); return true; }
      this.edit({kind: 'place', cau: this.d.cau, n: this.d.n, beat: this.cursor}); return true;
    }
    if (k === 'n' || k === '0') { this.edit({kind: 'nil', beat: this.cursor}); return true; }
    if (k === 'Delete' || k === 'Backspace') {
      const r = this.run();
      if (r) this.edit({kind: 'delete', beat: r[0], steps: r[1]});
      else { this.flash('select steps to delete (click one, or drag across the lane)', true); this.drawNote(); }
      return true;
    }
    if (k === 'Escape' && this.sel) { this.sel = null; this.send(); this.draw(); return true; }
    return false;
  }

  // -- the mouse -------------------------------------------------------------------------------------------------

  hit(ev) {
    const r = this.plot.getBoundingClientRect(), px = ev.clientX - r.left, py = ev.clientY - r.top;
    const node = ev.target.closest ? ev.target.closest('[data-i]') : null;
    const i = node ? Number(node.getAttribute('data-i')) : null;
    let edge = false;
    if (node) { const b = node.getBoundingClientRect(); edge = b.right - ev.clientX <= EDGE_PX && b.width > 3 * EDGE_PX; }
    return {px, py, i, edge};
  }

  down(ev) {
    if (ev.button !== 0 || !this.d) return;
    const h = this.hit(ev);
    this.drag = {...h, x0: ev.clientX, moved: false, mode: h.i === null ? 'box' : h.edge ? 'resize' : 'move'};
    this.plot.setPointerCapture(ev.pointerId);
    ev.preventDefault();  // no text selection while dragging; and so no focus change: let go of a field's focus here,
    // so that the keys pressed next go to the lane, not to the field typed in last
    const f = document.activeElement;
    if (f && f !== document.body && typeof f.blur === 'function') f.blur();
  }

  move(ev) {
    const d = this.drag;
    if (!d) {  // the cursor's shape says what a press would do
      const h = this.hit(ev);
      this.plot.style.cursor = h.i === null ? 'crosshair' : h.edge ? 'ew-resize' : 'grab';
      return;
    }
    if (Math.abs(ev.clientX - d.x0) >= DRAG_PX) d.moved = true;
    if (!d.moved) return;
    const r = this.plot.getBoundingClientRect(), px = ev.clientX - r.left, rows = this.rows();
    const s = this.steps(), st = starts(s);
    if (d.mode === 'box') {
      const l = Math.min(px, d.px), w = Math.abs(px - d.px);
      Object.assign(this.band.style, {display: 'block', left: l + 'px', width: w + 'px',
        top: rows.steps[0] + 'px', height: rows.steps[1] + 'px'});
    } else if (d.mode === 'resize') {
      const n = Math.max(1, this.nearestBeat(this.t(px)) - st[d.i]);
      d.to_n = n;
      const l = this.x(this.beatTime(st[d.i])), rr = this.x(this.beatTime(st[d.i] + n));
      Object.assign(this.ghost.style, {display: 'block', left: l + 'px', width: Math.max(2, rr - l) + 'px',
        top: rows.steps[0] + 2 + 'px', height: rows.steps[1] - 4 + 'px'});
      this.ghost.textContent = `${n} beat${n === 1 ? '' : 's'}`;
    } else {
      const inSel = this.sel && d.i >= this.sel[0] && d.i <= this.sel[1];
      const [lo, hi] = inSel ? this.sel : [d.i, d.i];
      const to = this.boundary(this.t(px));
      d.run = [lo, hi]; d.to = to;
      const x = this.x(this.beatTime(to < s.length ? st[to] : total(s)));
      Object.assign(this.ghost.style, {display: 'block', left: x - 2 + 'px', width: '4px',
        top: rows.steps[0] + 'px', height: rows.steps[1] + 'px'});
      this.ghost.textContent = '';
      this.plot.style.cursor = 'grabbing';
    }
  }

  boundary(time) {  // the step boundary (an index 0..len) nearest to ``time`` [s]
    const s = this.steps(), st = starts(s).concat([total(s)]);
    let best = 0, dist = Infinity;
    st.forEach((b, i) => { const dd = Math.abs(this.beatTime(b) - time); if (dd < dist) { dist = dd; best = i; } });
    return best;
  }

  up(ev) {
    this.inputAt = ev.timeStamp;
    const d = this.drag;
    this.drag = null;
    this.ghost.style.display = 'none';
    this.band.style.display = 'none';
    if (!d) return;
    const s = this.steps(), st = starts(s);
    if (!d.moved) {
      if (d.i !== null) {  // a click on a step selects it (Shift: the run from the selection to it)
        if (ev.shiftKey && this.sel) this.select(Math.min(this.sel[0], d.i), Math.max(this.sel[1], d.i));
        else this.select(d.i, d.i);
        return;
      }
      const beat = this.nearestBeat(this.t(d.px));
      if (this.d.places && this.d.cau) this.edit({kind: 'place', cau: this.d.cau, n: this.d.n, beat});
      else this.setCursor(beat);
      return;
    }
    const r = this.plot.getBoundingClientRect(), px = ev.clientX - r.left;
    if (d.mode === 'box') {  // the steps whose middle is inside the band
      const [ta, tb] = [this.t(Math.min(px, d.px)), this.t(Math.max(px, d.px))];
      const hit = s.map(([, n], i) => i).filter(i => {
        const m = (this.beatTime(st[i]) + this.beatTime(st[i] + s[i][1])) / 2;
        return m >= ta && m <= tb;
      });
      if (hit.length) this.select(hit[0], hit[hit.length - 1]);
    } else if (d.mode === 'resize') {
      const [cau, n] = s[d.i];
      if (d.to_n && d.to_n !== n) this.edit({kind: 'resize', beat: st[d.i], cau, n, to_n: d.to_n});
    } else if (d.run) {
      const [lo, hi] = d.run;
      if (d.to < lo || d.to > hi + 1) {
        const toBeat = d.to < s.length ? st[d.to] : total(s);
        const moved = s.slice(lo, hi + 1).map(x => x.slice());
        if (this.edit({kind: 'move', beat: st[lo], steps: moved, to_beat: toBeat})) {
          const at = d.to < lo ? d.to : d.to - (hi - lo + 1);
          this.sel = [at, at + hi - lo];
          this.send();
          this.draw();
        }
      }
    }
  }

  wheel(ev) {
    if (!this.view) return;
    ev.preventDefault();
    const [a, b] = this.view, w = b - a;
    if (ev.shiftKey || Math.abs(ev.deltaX) > Math.abs(ev.deltaY)) {
      const dx = (ev.shiftKey ? ev.deltaY : ev.deltaX) / this.g.len * w;
      this.setView([a + dx, b + dx], true);
      return;
    }
    const r = this.plot.getBoundingClientRect(), at = this.t(ev.clientX - r.left);
    const f = Math.exp(ev.deltaY / 500);
    this.setView([at - (at - a) * f, at + (b - at) * f], true);
  }
}

function esc(s) {
  return String(s).replace(/[&<>"']/g, c => ({'&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;', "'": '&#39;'}[c]));
}

export default function (component) {
  const {data, setStateValue, parentElement} = component;
  const root = parentElement.querySelector('.lane-root') || parentElement;
  if (!root.__lane) root.__lane = new Lane(root);
  root.__lane.render(data, setStateValue);
}
