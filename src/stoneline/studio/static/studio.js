// stoneline studio: the page. Plain JavaScript, no library, no network beyond this server's /api.
(function () {
"use strict";
var NS = "https://stoneline.invalid/ns";  // replaced below by the namespace the SVG declares
var KINDS = ["ridge", "valley", "boundary"];
var $ = function (id) { return document.getElementById(id); };
var job = null, status = null, lines = {}, order = [], selected = {}, hovered = null;
var undoStack = [], redoStack = [], shownVersion = -1, viewerLoaded = false, polling = null;

function say(text) { $("message").textContent = text || ""; }
function api(method, url, body) {
  var init = {method: method, headers: {}};
  if (body !== undefined) { init.headers["Content-Type"] = "application/json"; init.body = JSON.stringify(body); }
  return fetch(url, init).then(function (r) {
    var isJson = (r.headers.get("Content-Type") || "").indexOf("json") >= 0;
    return (isJson ? r.json() : r.text()).then(function (data) {
      if (!r.ok) { throw new Error((data && data.error) || ("HTTP " + r.status)); }
      return data;
    });
  });
}

// ------------------------------------------------------------------ files and jobs
function listFiles(dir) {
  api("GET", "/api/files" + (dir ? "?dir=" + encodeURIComponent(dir) : "")).then(function (l) {
    var sel = $("file");
    l.files.forEach(function (f) {
      var o = document.createElement("option");
      o.value = f.path; o.textContent = f.path + " (" + (f.size / 1e6).toFixed(1) + " MB)";
      sel.appendChild(o);
    });
    l.folders.slice(0, 20).forEach(function (d) { listFiles(d); });
  }).catch(function (e) { say(e.message); });
}
function openJob(body) {
  say("");
  api("POST", "/api/jobs", body).then(function (r) { attach(r.id); }).catch(function (e) { say(e.message); });
}
function attach(id) {
  job = id; lines = {}; order = []; selected = {}; undoStack = []; redoStack = []; shownVersion = -1;
  viewerLoaded = false;
  location.hash = "job=" + id;
  poll();
}
function poll() {
  if (polling) { clearTimeout(polling); }
  if (!job) { return; }
  api("GET", "/api/jobs/" + job).then(function (st) {
    status = st;
    $("progress").value = st.progress;
    $("stage").textContent = st.name + ": " + (st.state === "running" ? st.stage + "…" :
      st.state === "done" ? "done in " + st.seconds.toFixed(1) + " s" + (st.ran.length ? "" : " (cached)") :
      "stopped");
    $("cancel").disabled = st.state !== "running";
    $("export").disabled = st.state !== "done";
    if (st.state === "error") { say(st.error); }
    if (st.state === "done" && st.version !== shownVersion) { refresh(st.version); }
    polling = setTimeout(poll, st.state === "running" ? 200 : 1500);
  }).catch(function (e) { say(e.message); polling = setTimeout(poll, 3000); });
}
function refresh(version) {
  shownVersion = version;
  Promise.all([api("GET", "/api/jobs/" + job + "/lines"), fetch("/api/jobs/" + job + "/sheet.svg").then(function (r) {
    return r.text();
  })]).then(function (res) {
    lines = {}; order = [];
    res[0].forEach(function (ln) { lines[ln.id] = ln; order.push(ln.id); });
    Object.keys(selected).forEach(function (id) { if (!lines[id]) { delete selected[id]; } });
    showSheet(res[1]);
    if (!viewerLoaded) { loadViewer(); } else { update3d(); }
    updateButtons();
  }).catch(function (e) { say(e.message); });
}

// ------------------------------------------------------------------ the sheet (2D)
function showSheet(text) {
  var doc = new DOMParser().parseFromString(text, "image/svg+xml");
  var svg = doc.documentElement;
  NS = svg.getAttribute("xmlns:stoneline") || NS;
  svg.querySelectorAll("path").forEach(function (p) {
    var id = p.getAttributeNS(NS, "line");
    if (id) { p.setAttribute("data-line", id); }
  });
  var holder = $("sheet");
  holder.innerHTML = "";
  holder.appendChild(document.importNode(svg, true));
  paint();
}
function pathsOf(id) { return $("sheet").querySelectorAll('path[data-line="' + id + '"]'); }
function paint() {
  $("sheet").querySelectorAll("path.hover, path.selected").forEach(function (p) {
    p.classList.remove("hover"); p.classList.remove("selected");
  });
  Object.keys(selected).forEach(function (id) { pathsOf(id).forEach(function (p) { p.classList.add("selected"); }); });
  if (hovered) { pathsOf(hovered).forEach(function (p) { p.classList.add("hover"); }); }
  overlay3d();
  var n = Object.keys(selected).length;
  $("selection").textContent = n ? n + " line" + (n > 1 ? "s" : "") + " selected" : "nothing selected";
  updateButtons();
}
function select(id, add) {
  if (!add) { selected = {}; }
  if (id) { if (add && selected[id]) { delete selected[id]; } else { selected[id] = true; } }
  paint();
}
var drag = null;
function lineNear(x, y) {  // the line drawn within 6 px of (x, y), client pixels: thin strokes are hard to hit
  for (var r = 0; r <= 6; r += 2) {
    for (var dx = -r; dx <= r; dx += 2) {
      for (var dy = -r; dy <= r; dy += 2) {
        if (Math.max(Math.abs(dx), Math.abs(dy)) !== r) { continue; }
        var el = document.elementFromPoint(x + dx, y + dy);
        var id = el && el.getAttribute && el.getAttribute("data-line");
        if (id) { return id; }
      }
    }
  }
  return null;
}
$("sheet-pane").addEventListener("pointermove", function (ev) {
  if (drag) { return; }
  var id = lineNear(ev.clientX, ev.clientY);
  if (id !== hovered) { hovered = id; paint(); }
});
$("sheet-pane").addEventListener("pointerdown", function (ev) {
  var id = lineNear(ev.clientX, ev.clientY);
  if (id) { select(id, ev.shiftKey); return; }
  drag = true;
  lassoStart(ev.clientX, ev.clientY, ev.shiftKey, function (poly, add) {
    drag = null;
    if (small(poly)) { select(null, add); return; }
    if (!add) { selected = {}; }
    $("sheet").querySelectorAll("path[data-line]").forEach(function (p) {  // a stroke with a point inside
      var L = p.getTotalLength(), m = p.getScreenCTM();
      for (var k = 0; k <= 16; k++) {
        var q = p.getPointAtLength(L * k / 16);
        if (inside(poly, m.a * q.x + m.c * q.y + m.e, m.b * q.x + m.d * q.y + m.f)) {
          selected[p.getAttribute("data-line")] = true;
          break;
        }
      }
    });
    paint();
  });
});
window.addEventListener("pointermove", function (ev) { if (lasso) { lassoMove(ev.clientX, ev.clientY); } });
window.addEventListener("pointerup", function () { if (lasso) { lassoEnd(); } });

// ------------------------------------------------------------------ the lasso (page pixels), for both views
var lasso = null;
function lassoStart(x, y, add, done) { lasso = {pts: [[x, y]], add: add, done: done}; drawLasso(); }
function lassoMove(x, y) { lasso.pts.push([x, y]); drawLasso(); }
function lassoEnd() { var l = lasso; lasso = null; drawLasso(); l.done(l.pts, l.add); }
function drawLasso() {
  $("lasso").style.display = lasso ? "block" : "none";
  $("lasso-line").setAttribute("points", lasso ? lasso.pts.map(function (p) { return p.join(","); }).join(" ") : "");
}
function small(poly) {
  var xs = poly.map(function (p) { return p[0]; }), ys = poly.map(function (p) { return p[1]; });
  return Math.max.apply(null, xs) - Math.min.apply(null, xs) < 3 && Math.max.apply(null, ys) - Math.min.apply(null, ys) < 3;
}
function inside(poly, x, y) {  // even-odd rule
  var c = false;
  for (var i = 0, j = poly.length - 1; i < poly.length; j = i++) {
    var a = poly[i], b = poly[j];
    if ((a[1] > y) !== (b[1] > y) && x < (b[0] - a[0]) * (y - a[1]) / (b[1] - a[1]) + a[0]) { c = !c; }
  }
  return c;
}

var zoom = 1;
$("sheet-pane").addEventListener("wheel", function (ev) {  // the sheet zooms about the pointer
  ev.preventDefault();
  var pane = $("sheet-pane"), r = pane.getBoundingClientRect();
  var fx = (ev.clientX - r.left + pane.scrollLeft) / zoom, fy = (ev.clientY - r.top + pane.scrollTop) / zoom;
  zoom = Math.min(Math.max(zoom * Math.exp(-Math.max(Math.min(ev.deltaY * 0.002, 0.5), -0.5)), 1), 16);
  $("sheet").style.width = (100 * zoom) + "%";
  pane.scrollLeft = fx * zoom - (ev.clientX - r.left);
  pane.scrollTop = fy * zoom - (ev.clientY - r.top);
}, {passive: false});

// ------------------------------------------------------------------ the 3D view (viewer.html's WebGL)
function viewer() {
  var w = $("view").contentWindow;
  return w && w.stonelineViewer ? w.stonelineViewer : null;
}
function loadViewer() {
  var frame = $("view");
  frame.onload = function () {
    viewerLoaded = true;
    var v = viewer();
    if (!v) { return; }
    hook3d(v);
    kindColours(v.header.colors);
    update3d();
  };
  frame.src = "/api/jobs/" + job + "/viewer.html";
}
function kindColours(colors) {  // "colour the sheet by kind": the 3D view's colours (stoneline.labels)
  var css = KINDS.map(function (k) {
    return "#sheet.by-kind #layer-" + k.toUpperCase() + " { stroke: rgb(" + colors[k].join(",") + "); }";
  }).join("\n");
  var el = $("kind-colours") || document.head.appendChild(document.createElement("style"));
  el.id = "kind-colours";
  el.textContent = css;
}
function segments(ids) {
  var c = viewer().header.center, out = [];
  ids.forEach(function (id) {
    var p = lines[id].points;
    for (var i = 0; i + 1 < p.length; i++) {
      out.push(p[i][0] - c[0], p[i][1] - c[1], p[i][2] - c[2], p[i + 1][0] - c[0], p[i + 1][1] - c[1], p[i + 1][2] - c[2]);
    }
  });
  return out;
}
function update3d() {
  var v = viewer();
  if (!v) { return; }
  var all = [], layers = {};
  KINDS.forEach(function (k) {
    var ids = order.filter(function (id) { return !lines[id].removed && lines[id].kind === k; });
    var s = segments(ids);
    var vertices = ids.reduce(function (n, id) { return n + lines[id].points.length - (lines[id].closed ? 1 : 0); }, 0);
    layers[k] = {first: all.length / 3, segments: s.length / 6, polylines: ids.length, vertices: vertices};
    Array.prototype.push.apply(all, s);
  });
  v.setLines(new Float32Array(all), layers);
  overlay3d();
}
function overlay3d() {
  var v = viewer();
  if (!v) { return; }
  var ids = Object.keys(selected).filter(function (id) { return lines[id]; });
  if (hovered && lines[hovered] && !selected[hovered]) { ids.push(hovered); }
  v.setOverlay(new Float32Array(segments(ids)), [1, 0.35, 0]);
}
function pick3d(v, x, y) {  // the nearest drawn line within 8 px of (x, y), canvas pixels
  var c = v.header.center, best = null, bestD = 64;
  order.forEach(function (id) {
    var ln = lines[id];
    if (ln.removed) { return; }
    var prev = null;
    ln.points.forEach(function (p) {
      var q = v.project([p[0] - c[0], p[1] - c[1], p[2] - c[2]]);
      if (q && prev) {
        var dx = q[0] - prev[0], dy = q[1] - prev[1], L = dx * dx + dy * dy;
        var t = L > 0 ? Math.max(0, Math.min(1, ((x - prev[0]) * dx + (y - prev[1]) * dy) / L)) : 0;
        var ex = prev[0] + t * dx - x, ey = prev[1] + t * dy - y, d = ex * ex + ey * ey;
        if (d < bestD) { bestD = d; best = id; }
      }
      prev = q;
    });
  });
  return best;
}
function lasso3d(v, poly, add) {  // the lines with a vertex inside the lasso (page pixels)
  var c = v.header.center, f = $("view").getBoundingClientRect(), r = v.canvas.getBoundingClientRect();
  if (!add) { selected = {}; }
  order.forEach(function (id) {
    if (lines[id].removed) { return; }
    var hit = lines[id].points.some(function (p) {
      var q = v.project([p[0] - c[0], p[1] - c[1], p[2] - c[2]]);
      return q && inside(poly, q[0] + r.left + f.left, q[1] + r.top + f.top);
    });
    if (hit) { selected[id] = true; }
  });
  paint();
}
function hook3d(v) {
  var down = null;
  function page(ev) { var f = $("view").getBoundingClientRect(); return [ev.clientX + f.left, ev.clientY + f.top]; }
  // Alt + drag: a lasso (in the capture phase, before the viewer turns the view)
  v.canvas.addEventListener("pointerdown", function (ev) {
    if (!ev.altKey) { return; }
    ev.stopImmediatePropagation();
    ev.preventDefault();
    var p = page(ev);
    lassoStart(p[0], p[1], ev.shiftKey, function (poly, add) { if (!small(poly)) { lasso3d(v, poly, add); } });
  }, true);
  v.canvas.addEventListener("pointermove", function (ev) {
    if (!lasso) { return; }
    ev.stopImmediatePropagation();
    var p = page(ev);
    lassoMove(p[0], p[1]);
  }, true);
  v.canvas.addEventListener("pointerup", function (ev) {
    if (!lasso) { return; }
    ev.stopImmediatePropagation();
    lassoEnd();
  }, true);
  v.canvas.addEventListener("pointerdown", function (ev) { down = {x: ev.clientX, y: ev.clientY}; });
  v.canvas.addEventListener("pointerup", function (ev) {
    if (down && Math.abs(ev.clientX - down.x) + Math.abs(ev.clientY - down.y) < 4) {
      var r = v.canvas.getBoundingClientRect();
      select(pick3d(v, ev.clientX - r.left, ev.clientY - r.top), ev.shiftKey);
    }
    down = null;
  });
  v.canvas.addEventListener("pointermove", function (ev) {
    if (ev.buttons) { return; }
    var r = v.canvas.getBoundingClientRect();
    var id = pick3d(v, ev.clientX - r.left, ev.clientY - r.top);
    if (id !== hovered) { hovered = id; paint(); }
  });
  v.canvas.ownerDocument.addEventListener("keydown", keys);
}

// ------------------------------------------------------------------ edits, undo, redo
function send(change, inverse) {
  return api("POST", "/api/jobs/" + job + "/edits", change).then(function () {
    undoStack.push({change: change, inverse: inverse});
    redoStack = [];
    poll();
  }).catch(function (e) { say(e.message); });
}
function chosen() { return Object.keys(selected).filter(function (id) { return lines[id]; }); }
function removeSelected() {
  var ids = chosen().filter(function (id) { return !lines[id].removed; });
  if (ids.length) { send({remove: ids}, {restore: ids}); }
}
function restoreSelected() {
  var ids = chosen().filter(function (id) { return lines[id].removed; });
  if (ids.length) { send({restore: ids}, {remove: ids}); }
}
function retype(kind) {
  var ids = chosen().filter(function (id) { return lines[id].kind !== kind; });
  if (!ids.length) { return; }
  var to = {}, back = {};
  ids.forEach(function (id) { to[id] = kind; back[id] = lines[id].kind; });
  send({kind: to}, {kind: back});
}
function replay(from, to, key) {
  var op = from.pop();
  if (!op) { return; }
  api("POST", "/api/jobs/" + job + "/edits", op[key]).then(function () { to.push(op); poll(); updateButtons(); })
    .catch(function (e) { from.push(op); say(e.message); });
}
function undo() { replay(undoStack, redoStack, "inverse"); }
function redo() { replay(redoStack, undoStack, "change"); }
function updateButtons() {
  var ids = chosen();
  var ready = status && status.state === "done";
  $("delete").disabled = !ready || !ids.some(function (id) { return !lines[id].removed; });
  $("restore").disabled = !ready || !ids.some(function (id) { return lines[id].removed; });
  KINDS.forEach(function (k) { $("to-" + k).disabled = !ready || !ids.length; });
  $("undo").disabled = !undoStack.length;
  $("redo").disabled = !redoStack.length;
}
function keys(ev) {
  if (ev.target && /INPUT|SELECT|TEXTAREA/.test(ev.target.tagName)) { return; }
  var k = ev.key.toLowerCase();
  if (k === "delete" || k === "backspace") { removeSelected(); ev.preventDefault(); }
  else if ((ev.ctrlKey || ev.metaKey) && k === "z") { if (ev.shiftKey) { redo(); } else { undo(); } ev.preventDefault(); }
  else if ((ev.ctrlKey || ev.metaKey) && k === "y") { redo(); ev.preventDefault(); }
  else if (k === "r" && !ev.ctrlKey) { retype("ridge"); }
  else if (k === "v" && !ev.ctrlKey) { retype("valley"); }
  else if (k === "b" && !ev.ctrlKey) { retype("boundary"); }
  else if (k === "escape") { select(null, false); }
}
document.addEventListener("keydown", keys);

// ------------------------------------------------------------------ settings
function options() {
  var o = {sigma: parseFloat($("sigma").value), min_length: parseFloat($("min_length").value),
           smooth: parseInt($("smooth").value, 10), paper: $("paper").value, shading: $("shading").value,
           section: $("section").value || "auto", relief: $("relief").value};
  var views = [];
  $("views").querySelectorAll("input:checked").forEach(function (b) { views.push(b.value); });
  o.views = views.join(",") || "front";
  if ($("scale").value.trim()) { o.scale = $("scale").value.trim(); }
  if ($("pen").value.trim()) { o.pen = $("pen").value.trim(); }
  return o;
}
var pendingRun = null;
function applySettings() {
  if (!job) { return; }
  say("");
  api("POST", "/api/jobs/" + job + "/options", {options: options()}).then(function () { poll(); })
    .catch(function (e) { say(e.message); });
}
["sigma", "min_length", "smooth"].forEach(function (id) {
  $(id).addEventListener("input", function () {
    $(id + "-out").textContent = $(id).value;
    if (pendingRun) { clearTimeout(pendingRun); }
    pendingRun = setTimeout(applySettings, 300);  // a slider reruns once it rests
  });
});
$("apply").addEventListener("click", applySettings);
$("by-kind").addEventListener("change", function () { $("sheet").classList.toggle("by-kind", $("by-kind").checked); });

// ------------------------------------------------------------------ buttons
$("open").addEventListener("click", function () {
  if ($("file").value) { openJob({path: $("file").value, options: options()}); }
});
$("demo").addEventListener("click", function () { openJob({path: "@demo", options: options()}); });
$("upload").addEventListener("change", function () {
  var f = $("upload").files[0];
  if (!f) { return; }
  say("uploading " + f.name + "…");
  fetch("/api/upload?name=" + encodeURIComponent(f.name), {method: "POST", body: f}).then(function (r) {
    return r.json().then(function (d) { if (!r.ok) { throw new Error(d.error); } return d; });
  }).then(function (d) { say(""); attach(d.id); }).catch(function (e) { say(e.message); });
});
$("cancel").addEventListener("click", function () { api("POST", "/api/jobs/" + job + "/cancel").then(poll); });
$("delete").addEventListener("click", removeSelected);
$("restore").addEventListener("click", restoreSelected);
KINDS.forEach(function (k) { $("to-" + k).addEventListener("click", function () { retype(k); }); });
$("undo").addEventListener("click", undo);
$("redo").addEventListener("click", redo);
$("export").addEventListener("click", function () {
  api("POST", "/api/jobs/" + job + "/export", {folder: $("folder").value}).then(function (r) {
    $("files").innerHTML = "";
    $("files").appendChild(document.createTextNode("Written to " + r.folder + ": "));
    r.files.forEach(function (name) {
      var a = document.createElement("a");
      a.href = "/api/jobs/" + job + "/files/" + name;
      a.textContent = name;
      if (["drawing.svg", "drawing.pdf", "drawing.dxf", "drawing.png", "lines.ply", "edits.json"].indexOf(name) >= 0) {
        $("files").appendChild(a);
        $("files").appendChild(document.createTextNode(" "));
      }
    });
  }).catch(function (e) { say(e.message); });
});

// ------------------------------------------------------------------ start: the job in the address, or the newest
listFiles("");
var m = /job=([0-9a-f]+)/.exec(location.hash);
if (m) { attach(m[1]); } else {
  api("GET", "/api/jobs").then(function (all) { if (all.length) { attach(all[all.length - 1].id); } });
}
window.stonelineStudio = {state: function () { return {job: job, status: status, selected: chosen(), lines: order.length}; },
                          select: select};
})();
