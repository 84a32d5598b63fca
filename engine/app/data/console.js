// The live station page (docs/console.md). Served by tiltlab itself; fetches nothing else.
// Snapshots arrive as server-sent events from /events; the control token, if any, is in the URL's
// fragment (#token=…), which the browser never sends to a server, and goes out only as the
// Authorization header of a control request.
"use strict";

const token = new URLSearchParams(location.hash.slice(1)).get("token");
const $ = (id) => document.getElementById(id);
let steps = null;
let last = null;

function hms(s) {
  if (s === null || s === undefined || !isFinite(s)) return "—";
  s = Math.max(0, Math.round(s));
  const h = Math.floor(s / 3600), m = Math.floor((s % 3600) / 60), r = s % 60;
  return `${h}:${String(m).padStart(2, "0")}:${String(r).padStart(2, "0")}`;
}
function ug(g) { return g === null || g === undefined ? "—" : (g * 1e6).toFixed(3); }
function deg(d) { return d === null || d === undefined ? "—" : `${d >= 0 ? "+" : ""}${d.toFixed(5)}°`; }
function gval(v) { return v === null || v === undefined ? "—" : `${v >= 0 ? "+" : ""}${v.toFixed(7)} g`; }
function li(text, cls) { const e = document.createElement("li"); e.textContent = text; if (cls) e.className = cls; return e; }

function buildSteps(list) {
  const ol = $("steps");
  ol.textContent = "";
  for (const s of list) {
    const e = li(s.text);
    e.value = s.index;
    e.id = `step-${s.index}`;
    e.title = `line ${s.line}`;
    ol.appendChild(e);
  }
  steps = list;
}

function render(data) {
  const st = data.static, lv = data.live;
  if (!steps) {
    buildSteps(st.steps);
    $("procedure").textContent = st.procedure;
    $("station").textContent = st.station + (st.simulated ? " (simulated)" : "");
    document.title = `tiltlab: ${st.procedure} on ${st.station}`;
  }
  const state = $("state");
  state.textContent = lv.state;
  state.className = `state ${lv.state}`;
  $("t").textContent = lv.t === null ? "—" : lv.t.toFixed(1);
  $("percent").textContent = Math.round(100 * lv.fraction);
  $("progress-fill").style.width = `${(100 * lv.fraction).toFixed(1)}%`;
  $("eta").textContent = lv.ended ? "—" : hms(lv.eta_s);
  for (const s of st.steps) {
    const e = $(`step-${s.index}`);
    const cls = s.index === lv.step && !lv.ended ? "current" : (lv.done_steps.includes(s.index) ? "done" : "");
    if (e.className !== cls) e.className = cls;
  }
  const pose = lv.pose_deg || {};
  for (const f of ["outer", "middle", "inner"]) $(`pose-${f}`).textContent = deg(pose[f]);
  const imu = lv.imu || {};
  for (const a of ["x", "y", "z"]) $(`imu-${a}`).textContent = gval(imu[a]);
  $("imu-state").textContent = imu.on ? `${imu.alive ? "alive" : "silent"}, ${imu.samples} samples` : "off";
  $("imu-temp").textContent = imu.temp === null || imu.temp === undefined ? "—" : `${imu.temp.toFixed(2)} °C`;
  if (st.units) renderUnits(st.units, lv.units || []);
  renderMeasurements(lv.measurements, st.units);
  const il = $("interlocks");
  il.textContent = "";
  for (const i of lv.interlocks) {
    const what = !i.armed ? "not armed" : (i.ok === null ? "unknown" : (i.ok ? "holds" : "TRIPPED"));
    il.appendChild(li(`${i.text}: ${what}`, !i.armed ? "unarmed" : (i.ok === false ? "tripped" : "ok")));
  }
  if (!lv.interlocks.length) il.appendChild(li("none", "unarmed"));
  const fl = $("faults");
  fl.textContent = "";
  for (const f of lv.faults) fl.appendChild(li(`t ${f.t} s (${f.source}): ${f.reason}`));
  if (!lv.faults.length) fl.appendChild(li("none", "none"));
  const lg = $("logs");
  lg.textContent = "";
  for (const l of lv.logs) lg.appendChild(li(`t ${l.t} s: ${l.message}`));
  const ended = $("ended");
  if (lv.ended) {
    ended.hidden = false;
    ended.textContent = `The run ${lv.ended.status}: ${lv.ended.reason}. Run folder: ${lv.run_dir}`;
    $("abort-confirm").hidden = true;
  }
  const rec = $("recording");
  if (lv.recording && !lv.ended) {
    const r = lv.recording, left = Math.max(0, r.t1 - (lv.t ?? r.t0));
    rec.hidden = false;
    rec.textContent = `recording: measurement #${r.measurement}, repeat ${r.repeat}/${r.repeats}` +
      (r.label ? ` (${r.label})` : "") + `: ${r.phase} window, ${left.toFixed(1)} s left`;
  } else {
    rec.hidden = true;
  }
  const canControl = !!token && lv.control_ready && !lv.ended;
  $("pause").disabled = !canControl || lv.state !== "running";
  $("resume").disabled = !canControl || lv.state !== "paused";
  $("abort").disabled = !canControl;
  drawPlot(data.plot);
}

// A station with several units: a column per unit, its serial, state and latest reading.
function renderUnits(units, readings) {
  $("units").hidden = false;
  const head = $("units-head");
  if (head.children.length !== units.length + 1) {
    head.textContent = "";
    const th = document.createElement("th");
    th.textContent = "unit";
    head.appendChild(th);
    for (const u of units) {
      const c = document.createElement("th");
      c.textContent = `${u.name} (${u.unit})`;
      head.appendChild(c);
    }
  }
  const by = {};
  for (const r of readings) by[r.name] = r;
  const rows = [
    ["state", (r) => r.lost ? `lost: ${r.lost}` : (r.on ? `${r.alive ? "alive" : "silent"}, ${r.samples} samples` : "off")],
    ["x", (r) => gval(r.x)], ["y", (r) => gval(r.y)], ["z", (r) => gval(r.z)],
  ];
  const body = $("units-body");
  body.textContent = "";
  for (const [label, cell] of rows) {
    const tr = document.createElement("tr");
    const th = document.createElement("th");
    th.textContent = label;
    tr.appendChild(th);
    for (const u of units) {
      const td = document.createElement("td");
      td.textContent = by[u.name] ? cell(by[u.name]) : "—";
      tr.appendChild(td);
    }
    body.appendChild(tr);
  }
}

function verdictClass(v, verdict) {
  return !v ? "v-pending" : ({resolved: "v-resolved", unresolved: "v-unresolved"}[verdict] || "v-other");
}

function renderMeasurements(list, units) {
  const body = document.querySelector("#measurements tbody");
  body.textContent = "";
  if (units) {  // a column per unit: its own expected increment, difference and verdict
    const head = document.querySelector("#measurements thead tr");
    if (!head.dataset.units) {
      head.dataset.units = "1";
      head.textContent = "";
      for (const t of ["id", "step", "rep", "axis", ...units.map((u) => `${u.name} (${u.unit})`)]) {
        const th = document.createElement("th");
        th.textContent = t;
        head.appendChild(th);
      }
    }
  }
  for (const m of list) {
    for (const a of m.axes) {
      const tr = document.createElement("tr");
      if (units) {
        for (const c of [m.id, m.step, m.repeat, a]) {
          const td = document.createElement("td");
          td.textContent = String(c);
          tr.appendChild(td);
        }
        for (const u of units) {
          const own = (m.units || {})[u.name];
          const v = own && own.verdict ? own.verdict[a] : null;
          const verdict = !own ? "—" : (own.lost ? "lost" : (v ? v.verdict : "deciding…"));
          const td = document.createElement("td");
          td.textContent = own ? `${verdict}: ${v ? ug(v.difference_g) : "—"} of ${ug(own.expected_g[a])} µg` : "—";
          td.className = own && own.lost ? "v-other" : verdictClass(v, verdict);
          tr.appendChild(td);
        }
        tr.dataset.measurement = m.id;
        tr.dataset.axis = a;
        body.appendChild(tr);
        continue;
      }
      const v = m.verdict ? m.verdict[a] : null;
      const verdict = v ? v.verdict : "deciding…";
      const cells = [m.id, m.step, m.repeat, a, ug(m.expected_g[a]), v ? ug(v.difference_g) : "—", verdict];
      cells.forEach((c, i) => {
        const td = document.createElement("td");
        td.textContent = String(c);
        if (i === 6) td.className = verdictClass(v, verdict);
        tr.appendChild(td);
      });
      tr.dataset.measurement = m.id;
      tr.dataset.axis = a;
      body.appendChild(tr);
    }
  }
}

function drawPlot(p) {
  const c = $("plot"), ctx = c.getContext("2d");
  const W = c.width, H = c.height, left = 74, band = (H - 24) / 3;
  ctx.clearRect(0, 0, W, H);
  ctx.font = "11px sans-serif";
  $("plot-points").textContent = p.t.length;
  const micro = p.unit === "µg";
  $("plot-reference").textContent = micro ? `In µg relative to ${p.reference}, from its start`
                                          : "The last 10 minutes of station time in g";
  const colours = {x: "#1f77b4", y: "#2ca02c", z: "#d62728"};
  const t0 = p.t.length ? p.t[0] : 0, t1 = p.t.length ? p.t[p.t.length - 1] : 1;
  const span = Math.max(t1 - t0, 1e-9);
  ["x", "y", "z"].forEach((a, k) => {
    const ys = p[a], top = 4 + k * band, h = band - 8;
    ctx.strokeStyle = "#ddd";
    ctx.strokeRect(left, top, W - left - 6, h);
    ctx.fillStyle = colours[a];
    ctx.fillText(a, 6, top + 12);
    if (!ys.length) return;
    let lo = Math.min(...ys, micro ? 0 : Infinity), hi = Math.max(...ys, micro ? 0 : -Infinity);
    const least = micro ? 1 : 1e-9;  // µg: at least ±0.5 µg shown; g: as before
    if (hi - lo < least) { lo -= least / 2; hi += least / 2; }
    ctx.fillStyle = "#555";
    ctx.fillText(micro ? `${hi.toFixed(2)} µg` : `${hi.toFixed(6)}`, 8, top + 10);
    ctx.fillText(micro ? `${lo.toFixed(2)} µg` : `${lo.toFixed(6)}`, 8, top + h);
    ctx.strokeStyle = colours[a];
    ctx.beginPath();
    ys.forEach((y, i) => {
      const x = left + (W - left - 6) * (p.t[i] - t0) / span;
      const yy = top + h - h * (y - lo) / (hi - lo);
      if (i === 0) ctx.moveTo(x, yy); else ctx.lineTo(x, yy);
    });
    ctx.stroke();
  });
  ctx.fillStyle = "#555";
  if (p.t.length) ctx.fillText(`t ${t0.toFixed(0)} … ${t1.toFixed(0)} s`, left, H - 6);
}

async function control(action) {
  const msg = $("control-message");
  try {
    const r = await fetch("/api/control", {method: "POST", headers: {"Content-Type": "application/json",
      "Authorization": `Bearer ${token}`}, body: JSON.stringify({action})});
    const j = await r.json();
    msg.textContent = j.message;
  } catch (e) {
    msg.textContent = `request failed: ${e}`;
  }
}

function connect() {
  const es = new EventSource("/events");
  es.onopen = () => { $("link").textContent = "live"; };
  es.onmessage = (ev) => { last = JSON.parse(ev.data); render(last); };
  es.onerror = () => { $("link").textContent = last && last.live.ended ? "run over" : "reconnecting…"; };
}

document.addEventListener("DOMContentLoaded", () => {
  if (token) {
    $("role").textContent = "control";
    $("role").className = "role control";
  }
  $("pause").addEventListener("click", () => control("pause"));
  $("resume").addEventListener("click", () => control("resume"));
  $("abort").addEventListener("click", () => { $("abort-confirm").hidden = false; });
  $("abort-no").addEventListener("click", () => { $("abort-confirm").hidden = true; });
  $("abort-yes").addEventListener("click", () => { $("abort-confirm").hidden = true; control("abort"); });
  connect();
});
