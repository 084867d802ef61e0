// taskupdate dashboard page: plain JS, no build step, nothing fetched from elsewhere.
// Every string from the server (robot ids, regions, events: all from the wire) goes into the DOM as text
// (textContent, createTextNode) or as a plain attribute value; never innerHTML, never markup.
"use strict";
(() => {
  const SVGNS = "http://www.w3.org/2000/svg";
  const TOKEN = document.querySelector('meta[name="taskupdate-token"]').getAttribute("content");
  const STATUSES = new Set(["starting", "executing", "replanning", "waiting", "cycling", "idle", "error", "lost",
    "unknown"]);
  const LEVELS = new Set(["debug", "info", "warning", "error"]);
  const MAX_EVENTS = 500;
  const W = 800, H = 560, PAD = 60;

  const $ = (id) => document.getElementById(id);
  function h(tag, cls, ...children) {
    const e = document.createElement(tag);
    if (cls) e.className = cls;
    for (const c of children) e.append(c instanceof Node ? c : document.createTextNode(String(c ?? "")));
    return e;
  }
  function s(tag, attrs, text) {
    const e = document.createElementNS(SVGNS, tag);
    for (const [k, v] of Object.entries(attrs || {})) e.setAttribute(k, String(v));
    if (text !== undefined) e.textContent = String(text);
    return e;
  }
  const fmt = (c) => (c === null || c === undefined ? "inf" : Number(c).toFixed(3));
  const list = (xs) => "[" + (xs || []).map((x) => (x === null ? "-" : String(x))).join(", ") + "]";

  // ---- state -------------------------------------------------------------------------------------------
  let hello = null, state = null, where = {}, palette = ["#e64d40"], extraRegions = [];
  const events = [];
  const stats = { frames: 0, latencies: [], lastStamp: {} };  // read by bench/dashboard.py
  window.__taskupdateDashboard = stats;
  const prevStatus = {};

  // ---- map ---------------------------------------------------------------------------------------------
  function computeLayout() {
    const pos = Object.assign({}, hello.map.positions);
    const names = hello.map.regions.concat(extraRegions.filter((r) => !(r in pos)));
    const known = Object.values(pos);
    const rest = names.filter((r) => !(r in pos));
    const cx = known.length ? known.reduce((a, p) => a + p[0], 0) / known.length : 0;
    const cy = known.length ? known.reduce((a, p) => a + p[1], 0) / known.length : 0;
    const rad = Math.max(2, rest.length / 2) + Math.max(0, ...known.map((p) => Math.hypot(p[0] - cx, p[1] - cy)));
    rest.forEach((r, i) => {
      const a = 2 * Math.PI * i / rest.length;
      pos[r] = [cx + rad * Math.cos(a), cy + rad * Math.sin(a)];
    });
    const xs = Object.values(pos).map((p) => p[0]), ys = Object.values(pos).map((p) => p[1]);
    const x0 = Math.min(...xs, 0), x1 = Math.max(...xs, 1), y0 = Math.min(...ys, 0), y1 = Math.max(...ys, 1);
    const k = Math.min((W - 2 * PAD) / Math.max(x1 - x0, 1e-9), (H - 2 * PAD) / Math.max(y1 - y0, 1e-9));
    where = {};
    for (const [r, p] of Object.entries(pos)) {  // y up in the scenario, down in SVG
      where[r] = [PAD + (p[0] - x0) * k + ((W - 2 * PAD) - (x1 - x0) * k) / 2,
        H - PAD - (p[1] - y0) * k - ((H - 2 * PAD) - (y1 - y0) * k) / 2];
    }
  }

  function drawStatic() {
    const map = $("map");
    map.replaceChildren();
    const moves = s("g", { id: "moves" }), regions = s("g", { id: "regions" });
    for (const [a, b, c] of hello.map.moves) {
      if (!(a in where) || !(b in where)) continue;
      const [x1, y1] = where[a], [x2, y2] = where[b];
      moves.append(s("line", { x1, y1, x2, y2, class: "move" }));
      moves.append(s("text", { x: (x1 + x2) / 2, y: (y1 + y2) / 2 - 6, class: "move-cost" }, Number(c).toFixed(1)));
    }
    for (const r of Object.keys(where)) {
      const [x, y] = where[r];
      const g = s("g", { class: "region" });
      g.setAttribute("data-region", r);
      g.append(s("circle", { cx: x, cy: y, r: 26 }));
      g.append(s("text", { x, y: y + 44, class: "region-label" }, r));
      regions.append(g);
    }
    map.append(moves, regions, s("g", { id: "plans" }), s("g", { id: "robot-marks" }), s("g", { id: "token" }));
  }

  function offset(i, n, r) {
    if (n <= 1) return [0, 0];
    const a = 2 * Math.PI * i / n;
    return [r * Math.cos(a), r * Math.sin(a)];
  }

  function drawDynamic() {
    const robots = state.robots;
    const unknown = robots.flatMap((r) => [r.region, ...r.plan.prefix, ...r.plan.cycle])
      .filter((x) => typeof x === "string" && !(x in where) && !extraRegions.includes(x));
    if (unknown.length) {
      extraRegions.push(...new Set(unknown));
      computeLayout();
      drawStatic();
    }
    const plans = $("plans"), marks = $("robot-marks"), tok = $("token");
    plans.replaceChildren(); marks.replaceChildren(); tok.replaceChildren();
    const n = robots.length, at = {};
    // where each robot stands: robots of one region on rings around it (8, then 14, 20, ... per ring)
    const byRegion = {};
    for (const r of robots) if (r.region in where) (byRegion[r.region] ||= []).push(r.id);
    const slot = {};
    for (const ids of Object.values(byRegion)) {
      let ring = 0, start = 0;
      while (start < ids.length) {
        const cap = ring === 0 ? 8 : 8 + 6 * ring, k = Math.min(cap, ids.length - start);
        for (let j = 0; j < k; j++) {
          const [ox, oy] = ids.length === 1 ? [0, 0] : offset(j, k, 16 + 11 * ring);
          slot[ids[start + j]] = [ox, oy];
        }
        start += k; ring += 1;
      }
    }
    const crowded = Object.values(byRegion).some((ids) => ids.length > 8);
    robots.forEach((r, i) => {
      const colour = palette[r.colour % palette.length];
      const [dx, dy] = offset(i, n, Math.min(10, 2 + n));  // plans: a small offset per robot keeps them apart
      const pt = (reg) => (reg in where ? [where[reg][0] + dx, where[reg][1] + dy] : null);
      const path = (regs, closed) => {
        const pts = regs.map(pt).filter(Boolean);
        if (closed && pts.length) pts.push(pts[0]);
        if (pts.length === 1 || (pts.length >= 2 && pts.every((p) => p[0] === pts[0][0] && p[1] === pts[0][1]))) {
          const [x, y] = pts[0], rr = closed ? 15 : 13;  // staying in one region: a small loop around it
          return `M${(x - rr).toFixed(1)} ${y.toFixed(1)} a${rr} ${rr} 0 1 0 ${2 * rr} 0 a${rr} ${rr} 0 1 0 ${-2 * rr} 0`;
        }
        return pts.length >= 2 ? "M" + pts.map((p) => p[0].toFixed(1) + " " + p[1].toFixed(1)).join(" L") : null;
      };
      const pre = path(r.plan.prefix, false), cyc = path(r.plan.cycle, true);
      if (pre) {
        const p = s("path", { d: pre, class: "plan-prefix", stroke: colour });
        p.setAttribute("data-robot", r.id);
        plans.append(p);
      }
      if (cyc) {
        const p = s("path", { d: cyc, class: "plan-cycle", stroke: colour });
        p.setAttribute("data-robot", r.id);
        plans.append(p);
      }
      if (!(r.region in where)) return;
      const [sx, sy] = slot[r.id];
      let here = [where[r.region][0] + sx, where[r.region][1] + sy];
      if (r.moving_to in where && r.moving_to !== r.region) {  // a body on its way (docs/EXECUTION.md)
        const f = r.move_progress || 0, to = where[r.moving_to];
        here = [here[0] + (to[0] - where[r.region][0]) * f, here[1] + (to[1] - where[r.region][1]) * f];
      }
      at[r.id] = here;
      const g = s("g", { class: "robot st-" + (STATUSES.has(r.status) ? r.status : "other") + (r.rejoined ? " rejoined" : "") });
      g.setAttribute("data-robot", r.id);
      g.append(s("title", {}, `${r.id}: ${r.status ?? ""} in ${r.region}`));  // hover: who is who in a crowd
      g.append(s("circle", { cx: here[0], cy: here[1], r: crowded ? 6 : 9, fill: colour }));
      const left = sx < -0.5, below = sy > 0.5;  // the label away from the region's centre
      const lx = here[0] + (left ? -12 : 12), ly = here[1] + (below ? 18 : -10);
      if (!crowded || r.status === "lost") {  // a crowd shows its labels on hover only; a lost robot always
        g.append(s("text", { x: lx, y: ly, class: "robot-label", fill: colour, "text-anchor": left ? "end" : "start" },
          r.id));
      }
      if (r.status === "lost") {
        g.append(s("text", { x: lx, y: ly + (below ? 13 : -13), class: "lost-label",
          "text-anchor": left ? "end" : "start" }, "lost"));
      }
      marks.append(g);
    });
    const t = state.token;
    if (t && at[t.to]) {
      const [x, y] = at[t.to];
      const d = `M${x} ${y - 24} L${x + 9} ${y - 15} L${x} ${y - 6} L${x - 9} ${y - 15} Z`;
      tok.append(s("path", { d, class: "token-mark" }));
      tok.append(s("text", { x: x - 12, y: y - 28, class: "token-label" }, "token"));
    }
    $("token-line").textContent = t ? `token: task ${t.task_id} → ${t.to} (hop ${t.hop}), alpha ${list(t.alpha)}`
      : "token: -";
  }

  // ---- tables ------------------------------------------------------------------------------------------
  // what each part of the page was last drawn from: a part (a table row) is rebuilt only when its input
  // changed, not at every frame (100 robots at 5 Hz: the page's redraws were most of the browser's CPU)
  const drawn = {};
  function changed(part, ...inputs) {
    const key = JSON.stringify(inputs);
    if (drawn[part] === key) return false;
    drawn[part] = key;
    return true;
  }

  const rows = new Map();  // robot id -> { key, tr }
  function drawRobots() {
    const body = document.querySelector("#robots tbody");
    const seen = new Set();
    let prev = null;
    for (const r of state.robots) {
      const key = JSON.stringify([r.id, r.colour, r.status, r.rejoined, r.insecure, r.sequencer, r.assigned, r.subtasks,
        r.region, r.step, r.task_id, r.satisfied, r.prefix_complete]);
      let row = rows.get(r.id);
      if (!row || row.key !== key) {
        const tr = robotRow(r);
        if (row) row.tr.replaceWith(tr);
        row = { key, tr };
        rows.set(r.id, row);
      }
      const next = prev ? prev.nextSibling : body.firstChild;
      if (row.tr !== next) body.insertBefore(row.tr, next);
      prev = row.tr;
      seen.add(r.id);
    }
    for (const [id, row] of rows) {
      if (!seen.has(id)) { row.tr.remove(); rows.delete(id); }
    }
  }

  function robotRow(r) {
    const sw = h("span", "swatch");
    sw.style.backgroundColor = palette[r.colour % palette.length];  // CSSOM, not a style attribute
    const st = h("span", "status st-" + (STATUSES.has(r.status) ? r.status : "other"), r.status ?? "");
    const cells = [h("td", null, sw, r.id), h("td", null, st)];
    if (r.rejoined) cells[1].append(h("span", "badge rejoined", "rejoined"));
    if (r.insecure) cells[1].append(h("span", "badge insecure", "insecure"));
    if (r.sequencer) cells[1].append(h("span", "badge sequencer", "sequencer"));  // orders the team's tasks
    const assigned = r.assigned.map((j, k) => (r.subtasks[k] ? `${j}: ${r.subtasks[k]}` : String(j))).join("; ");
    cells.push(h("td", null, r.region ?? "-"), h("td", "num", r.step ?? "-"), h("td", null, r.task_id ?? "-"),
      h("td", "formula", assigned || "-"), h("td", null, list(r.satisfied)),
      h("td", r.prefix_complete ? "done" : null, r.prefix_complete ? "complete" : "-"));
    const tr = h("tr", r.status === "lost" ? "row-lost" : null, ...cells);
    tr.setAttribute("data-robot", r.id);
    return tr;
  }

  function allocationBlock(a) {
    const div = h("div", "allocation");
    div.setAttribute("data-task", a.task_id ?? "");
    div.append(h("div", "alloc-head", h("strong", null, a.task_id), ` ${a.mode ?? ""} / ${a.algorithm ?? ""}`,
      a.time_from_injection === null || a.time_from_injection === undefined ? ""
        : `, ${Number(a.time_from_injection).toFixed(2)} s from injection`));
    const alpha = h("div", "alpha", "alpha ", h("code", "alpha-value", list(a.alpha)));
    div.append(alpha);
    const tbl = h("table", "costs");
    for (const [rid, subs] of Object.entries(a.assignments || {})) {
      const names = subs.map((j) => (a.subtasks && a.subtasks[j] ? `${j}: ${a.subtasks[j]}` : String(j))).join("; ");
      tbl.append(h("tr", null, h("td", null, rid), h("td", "num", fmt((a.costs || {})[rid])),
        h("td", "formula", names || "(none)")));
    }
    div.append(tbl);
    let totals = `total ${fmt(a.total_cost)}`;
    if (a.token_total !== null && a.token_total !== undefined) totals += `; token ${fmt(a.token_total)}`;
    if (a.optimal_total !== null && a.optimal_total !== undefined) totals += ` vs optimal ${fmt(a.optimal_total)}`;
    div.append(h("div", "totals", totals));
    if (a.unassigned && a.unassigned.length) div.append(h("div", "warn", "unassigned: " + list(a.unassigned)));
    return div;
  }

  function drawAllocations() {
    const box = $("allocations");
    box.replaceChildren();
    if (!state.allocations.length) box.append(h("p", "muted", "none yet"));
    for (const a of state.allocations) box.append(allocationBlock(a));
  }

  function drawInjections() {
    const box = $("inject-result");
    box.replaceChildren();
    const mine = state.injections.find((i) => i.task_id === lastInjected), msg = $("inject-status");
    if (mine && msg && mine.status !== "published") {
      msg.textContent = mine.status === "allocated" ? `${mine.task_id} allocated: alpha ${list(mine.allocation.alpha)}`
        : `${mine.task_id} rejected: ${mine.reason ?? ""}`;
      msg.className = mine.status === "allocated" ? "ok" : "check-error";
    }
    for (const i of state.injections) {
      const div = h("div", "injection inj-" + (["published", "allocated", "rejected"].includes(i.status) ? i.status : "other"));
      div.setAttribute("data-task", i.task_id);
      div.append(h("div", null, h("strong", null, i.task_id), " " + i.status + (i.reason ? ": " + i.reason : "")));
      if (i.allocation) div.append(allocationBlock(i.allocation));
      else if (i.status === "published") div.append(h("div", "muted", "waiting for the allocation…"));
      box.append(div);
    }
  }

  function drawHeader() {
    const c = state.counters;
    $("counters").textContent = `robots ${c.robots} · rejected ${c.rejected} · invalid ${c.invalid}`;
    $("namespace").textContent = "namespace " + state.namespace;
    const box = $("warnings");  // clock offsets, key compromise, team file mismatch: they stay in view
    box.replaceChildren(...(state.warnings || []).map((w) => h("div", "warning", w)));
  }

  function alertChanges() {
    for (const r of state.robots) {
      const before = prevStatus[r.id];
      if (before !== undefined && before !== "lost" && r.status === "lost") addAlert(`${r.id} lost`, "alert-lost");
      if (before === "lost" && r.status !== "lost") addAlert(`${r.id} rejoined`, "alert-rejoined");
      prevStatus[r.id] = r.status;
    }
  }

  function addAlert(text, cls) {
    const box = $("alerts");
    const a = h("div", "alert " + cls, text);
    box.prepend(a);
    while (box.children.length > 5) box.lastChild.remove();
    setTimeout(() => a.remove(), 15000);
  }

  // ---- events ------------------------------------------------------------------------------------------
  function eventItem(e) {
    const lvl = LEVELS.has(e.level) ? e.level : "info";
    const t = e.stamp ? new Date(e.stamp * 1000).toLocaleTimeString() : "";
    const li = h("li", "event level-" + lvl, h("span", "ev-time", t), h("span", "ev-level", lvl),
      h("span", "ev-sender", e.sender ?? ""), h("span", "ev-kind", e.kind ?? ""), h("span", "ev-msg", e.message ?? ""));
    li.setAttribute("data-level", lvl);
    return li;
  }

  function filterEvents() {
    const on = new Set([...document.querySelectorAll("#event-filters input[type=checkbox]")]
      .filter((c) => c.checked).map((c) => c.value));
    const text = $("event-text").value.toLowerCase();
    for (const li of $("events").children) {
      li.hidden = !on.has(li.getAttribute("data-level")) || (text && !li.textContent.toLowerCase().includes(text));
    }
  }

  function addEvents(evs, gap) {
    const ol = $("events");
    if (gap) ol.prepend(h("li", "event gap", "… older events were dropped"));
    for (const e of evs) {
      events.push(e);
      ol.prepend(eventItem(e));
    }
    while (events.length > MAX_EVENTS) events.shift();
    while (ol.children.length > MAX_EVENTS) ol.lastChild.remove();
    filterEvents();
  }

  // ---- tasks (`taskupdate status`'s rows) and the cancel control ------------------------------------------
  const FINISHED = new Set(["done", "cancelled", "rejected"]);
  const TASK_STATES = new Set(["queued", "pricing", "allocated", "executing", "cycling", "done", "cancelled",
    "unassignable", "rejected"]);
  let armed = null, armedTimer = null;  // a cancel button clicked once: the second click sends it
  const clock = (t) => (typeof t === "number" ? new Date(t * 1000).toLocaleTimeString() : "-");

  function taskText(t) {
    return [t.task_id, t.state, ...t.subtasks.flatMap((x) => [x.formula || "", x.robot || ""]),
      ...Object.keys(t.holders || {})].join(" ").toLowerCase();
  }

  function cancelButton(label, taskId, index) {
    const key = taskId + "#" + (index === null ? "*" : index);
    const b = h("button", index === null ? "cancel-task" : "cancel-subtask", armed === key ? "confirm cancel" : label);
    b.type = "button";
    b.setAttribute("data-task", taskId);
    if (index !== null) b.setAttribute("data-index", String(index));
    if (armed === key) b.classList.add("armed");
    b.addEventListener("click", () => onCancel(key, taskId, index));
    return b;
  }

  function taskRow(t) {
    const state = TASK_STATES.has(t.state) ? t.state : "other";
    const st = h("span", "task-state ts-" + state, t.state + (t.state === "queued" && t.position ? ` at ${t.position}` : ""));
    const can = Boolean(hello && hello.operator) && !FINISHED.has(t.state);
    const subs = h("td", "subtasks");
    for (const x of t.subtasks) {
      const line = h("div", "sub ss-" + x.state, `${x.index}: `, h("span", "sub-state", x.state),
        x.robot ? ` ${x.robot}` : "", " ", h("span", "formula", x.formula || "?"));
      line.setAttribute("data-index", String(x.index));
      if (x.reason) line.append(h("div", "warn", x.reason));
      if (can && t.subtasks.length > 1 && !["done", "cancelled", "unassigned"].includes(x.state)) {
        line.append(" ", cancelButton("cancel", t.task_id, x.index));
      }
      subs.append(line);
    }
    const holders = Object.entries(t.holders || {}).map(([r, js]) => `${r} ${list(js)}: ${fmt((t.costs || {})[r])}`);
    const tr = h("tr", null, h("td", null, t.task_id), h("td", null, st), subs, h("td", null, holders.join("; ") || "-"),
      h("td", null, clock(t.injected_at)), h("td", null, clock(t.allocated_at)),
      h("td", null, can ? cancelButton("cancel task", t.task_id, null) : ""));
    tr.setAttribute("data-task", t.task_id);
    tr.setAttribute("data-state", t.state);
    return tr;
  }

  function drawTasks() {
    const body = document.querySelector("#tasks tbody");
    body.replaceChildren();
    for (const t of state.tasks || []) body.append(taskRow(t));
    if (!(state.tasks || []).length) body.append(h("tr", null, h("td", "muted", "no tasks yet")));
    filterTasks();
  }

  function filterTasks() {
    const want = $("task-state").value, text = $("task-text").value.trim().toLowerCase();
    const byId = new Map((state && state.tasks || []).map((t) => [t.task_id, t]));
    for (const tr of document.querySelectorAll("#tasks tbody tr[data-task]")) {
      const t = byId.get(tr.getAttribute("data-task"));
      const okState = !want || (want === "open" ? !FINISHED.has(t.state) : t.state === want);
      tr.hidden = !(okState && (!text || taskText(t).includes(text)));
    }
  }

  async function onCancel(key, taskId, index) {
    if (armed !== key) {  // first click: arm (a cancel is not undone)
      armed = key;
      clearTimeout(armedTimer);
      armedTimer = setTimeout(() => { armed = null; if (state) drawTasks(); }, 5000);
      drawTasks();
      return;
    }
    armed = null;
    clearTimeout(armedTimer);
    const body = index === null ? { task_id: taskId } : { task_id: taskId, subtasks: [index] };
    const [ok, data] = await post("/api/cancel", body);
    const msg = $("cancel-status");
    msg.textContent = ok ? `cancel of ${taskId}${index === null ? "" : ` sub-task ${index}`} sent (${data.cancel_id})`
      : (data.error || "cancel failed");
    msg.className = ok ? "ok" : "check-error";
    if (state) drawTasks();
  }

  // ---- inject ------------------------------------------------------------------------------------------
  function formulas() {
    return $("inject-formulas").value.split("\n").map((x) => x.trim()).filter((x) => x.length);
  }

  async function post(path, body) {
    const r = await fetch(path, { method: "POST", headers: { "Content-Type": "application/json", "X-Taskupdate-Token": TOKEN },
      body: JSON.stringify(body), credentials: "same-origin" });
    let data;
    try { data = await r.json(); } catch (_) { data = { error: `HTTP ${r.status}` }; }
    return [r.ok, data];
  }

  let checkTimer = null, checkSeq = 0, lastCheckOk = false, lastInjected = null;
  function scheduleCheck() {
    clearTimeout(checkTimer);
    checkTimer = setTimeout(runCheck, 200);
  }

  async function runCheck() {
    const fs = formulas(), mine = ++checkSeq, box = $("inject-check");
    if (!fs.length) { box.replaceChildren(); lastCheckOk = false; updateSubmit(); return; }
    const [ok, data] = await post("/api/check", { subtasks: fs });
    if (mine !== checkSeq) return;
    box.replaceChildren();
    if (!ok) { box.append(h("div", "check-error", data.error || "check failed")); lastCheckOk = false; updateSubmit(); return; }
    lastCheckOk = data.results.every((r) => r.ok);
    data.results.forEach((r, j) => {
      const row = h("div", r.ok ? "check-ok" : "check-error");
      row.setAttribute("data-index", String(j));
      row.append(h("span", "check-index", `${j}: `));
      if (r.ok) row.append("ok" + (r.atoms && r.atoms.length ? " (" + r.atoms.join(", ") + ")" : ""));
      else {
        row.append(r.column ? `column ${r.column}: ` : "", r.error);
        if (r.column) {  // the formula with a caret under the column
          const pre = h("pre", "caret", fs[j] + "\n" + " ".repeat(Math.max(0, r.column - 1)) + "^");
          row.append(pre);
        }
      }
      box.append(row);
    });
    updateSubmit();
  }

  function updateSubmit() {
    const b = $("inject-submit");
    if (b) b.disabled = !lastCheckOk;
  }

  async function submit(ev) {
    ev.preventDefault();
    const b = $("inject-submit");
    if (!b || b.disabled) return;
    b.disabled = true;
    const mode = $("inject-mode").value;
    const [ok, data] = await post("/api/inject", mode ? { subtasks: formulas(), mode } : { subtasks: formulas() });
    const msg = $("inject-status");
    lastInjected = ok ? data.task_id : null;
    msg.textContent = ok ? `published ${data.task_id}; waiting for the allocation` : (data.error || "inject failed");
    msg.className = ok ? "ok" : "check-error";
    updateSubmit();
  }

  function setupInject() {
    $("inject-formulas").addEventListener("input", scheduleCheck);
    const form = $("inject-form");
    form.addEventListener("submit", submit);
    if (hello.operator) {
      const b = h("button", null, `inject as ${hello.operator}`);
      b.type = "submit"; b.id = "inject-submit"; b.disabled = true;
      $("inject-controls").append(b, h("span", null, " "), h("span", null));
      $("inject-controls").lastChild.id = "inject-status";
      $("mode-badge").textContent = "signs as " + hello.operator + (hello.insecure ? " (INSECURE: unsigned)" : "");
      $("mode-badge").className = "badge operator";
    } else {
      const note = $("readonly-note");
      note.hidden = false;
      note.textContent = (hello.read_only_reason || "read-only") +
        ". Formulas are still checked; start the dashboard with an operator key (--keys DIR, or --key FILE --team FILE) to inject.";
      $("mode-badge").textContent = "read-only";
      $("mode-badge").className = "badge readonly";
    }
  }

  // ---- connection --------------------------------------------------------------------------------------
  function onMessage(msg) {
    if (msg.type === "hello") {
      const first = hello === null;
      hello = msg;
      for (const part of Object.keys(drawn)) delete drawn[part];  // a new layout or palette: draw all again
      rows.clear();
      document.querySelector("#robots tbody").replaceChildren();
      palette = hello.map.palette && hello.map.palette.length ? hello.map.palette : palette;
      $("scenario-name").textContent = hello.map.name || "";
      computeLayout();
      drawStatic();
      if (first) setupInject();
      return;
    }
    if (msg.type !== "update") return;
    stats.frames += 1;
    if (msg.state) {
      state = msg.state;
      const now = Date.now() / 1000;
      for (const r of state.robots) {
        if (typeof r.stamp === "number" && r.stamp !== stats.lastStamp[r.id]) {
          stats.lastStamp[r.id] = r.stamp;
          stats.latencies.push(now - r.stamp);
          if (stats.latencies.length > 20000) stats.latencies.splice(0, 10000);
        }
      }
      if (changed("header", state.counters, state.namespace, state.warnings)) drawHeader();
      if (changed("map", state.robots.map((r) => [r.id, r.colour, r.region, r.status, r.rejoined, r.plan,
        r.moving_to, r.move_progress]),
        state.token, extraRegions.length)) drawDynamic();
      drawRobots();
      if (changed("allocations", state.allocations)) drawAllocations();
      if (changed("injections", state.injections, lastInjected)) drawInjections();
      if (changed("tasks", state.tasks, armed)) drawTasks();
      alertChanges();
    }
    if (msg.events && msg.events.length) addEvents(msg.events, msg.gap);
  }

  let backoff = 500;
  function connect() {
    const ws = new WebSocket(`ws://${location.host}/ws?token=${encodeURIComponent(TOKEN)}`);
    ws.onopen = () => { backoff = 500; $("connection").textContent = "live"; $("connection").className = "conn-up"; };
    ws.onmessage = (m) => { try { onMessage(JSON.parse(m.data)); } catch (e) { console.error(e); } };
    ws.onclose = () => {
      $("connection").textContent = "disconnected, retrying…"; $("connection").className = "conn-down";
      setTimeout(connect, backoff); backoff = Math.min(backoff * 2, 10000);
    };
  }

  document.addEventListener("DOMContentLoaded", () => {
    for (const c of document.querySelectorAll("#event-filters input")) c.addEventListener("input", filterEvents);
    $("task-state").addEventListener("input", filterTasks);
    $("task-state").addEventListener("change", filterTasks);
    $("task-text").addEventListener("input", filterTasks);
    connect();
  });
})();
