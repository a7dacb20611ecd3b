// stoneline studio: the 3D view, viewer.html's own WebGL page in an iframe, driven through its
// window.stonelineViewer (docs/viewer.md): setLines, setOverlay, project, header, canvas.
import {$, KINDS, state} from "./state.js";
import {viewerUrl} from "./api.js";
import {inside, lassoActive, lassoEnd, lassoMove, lassoStart, small} from "./lasso.js";

// The viewer's API once its page has run, else null.
export function viewer() {
  var w = $("view").contentWindow;
  return w && w.stonelineViewer ? w.stonelineViewer : null;
}

// Load the job's viewer.html; once it is up, hook the studio's handlers to it and show the lines.
// ui = {select(id, add), paint(), keys(ev)}.
export function loadViewer(ui) {
  var frame = $("view");
  frame.onload = function () {
    state.viewerLoaded = true;
    var v = viewer();
    if (!v) { return; }
    hook3d(v, ui);
    kindColours(v.header.colors);
    update3d();
  };
  frame.src = viewerUrl(state.job);
}
function kindColours(colors) {  // "colour the sheet by kind": the 3D view's colours (stoneline.labels)
  var css = KINDS.map(function (k) {
    return "#sheet.by-kind #layer-" + k.toUpperCase() + " { stroke: rgb(" + colors[k].join(",") + "); }";
  }).join("\n");
  var el = $("kind-colours") || document.head.appendChild(document.createElement("style"));
  el.id = "kind-colours";
  el.textContent = css;
}
function segments(ids) {  // the lines as segment vertex pairs relative to the viewer's header.center
  var c = viewer().header.center, out = [];
  ids.forEach(function (id) {
    var p = state.lines[id].points;
    for (var i = 0; i + 1 < p.length; i++) {
      out.push(p[i][0] - c[0], p[i][1] - c[1], p[i][2] - c[2], p[i + 1][0] - c[0], p[i + 1][1] - c[1], p[i + 1][2] - c[2]);
    }
  });
  return out;
}

// The lines not removed, grouped by kind, replace the viewer's; then the overlay.
export function update3d() {
  var v = viewer();
  if (!v) { return; }
  var lines = state.lines, all = [], layers = {};
  KINDS.forEach(function (k) {
    var ids = state.order.filter(function (id) { return !lines[id].removed && lines[id].kind === k; });
    var s = segments(ids);
    var vertices = ids.reduce(function (n, id) { return n + lines[id].points.length - (lines[id].closed ? 1 : 0); }, 0);
    layers[k] = {first: all.length / 3, segments: s.length / 6, polylines: ids.length, vertices: vertices};
    Array.prototype.push.apply(all, s);
  });
  v.setLines(new Float32Array(all), layers);
  overlay3d();
}
// The selected lines and the hovered one, drawn over everything.
export function overlay3d() {
  var v = viewer();
  if (!v) { return; }
  var ids = Object.keys(state.selected).filter(function (id) { return state.lines[id]; });
  if (state.hovered && state.lines[state.hovered] && !state.selected[state.hovered]) { ids.push(state.hovered); }
  v.setOverlay(new Float32Array(segments(ids)), [1, 0.35, 0]);
}
function pick3d(v, x, y) {  // the nearest drawn line within 8 px of (x, y), canvas pixels
  var c = v.header.center, best = null, bestD = 64;
  state.order.forEach(function (id) {
    var ln = state.lines[id];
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
function lasso3d(v, poly, add, ui) {  // the lines with a vertex inside the lasso (page pixels)
  var c = v.header.center, f = $("view").getBoundingClientRect(), r = v.canvas.getBoundingClientRect();
  if (!add) { state.selected = {}; }
  state.order.forEach(function (id) {
    if (state.lines[id].removed) { return; }
    var hit = state.lines[id].points.some(function (p) {
      var q = v.project([p[0] - c[0], p[1] - c[1], p[2] - c[2]]);
      return q && inside(poly, q[0] + r.left + f.left, q[1] + r.top + f.top);
    });
    if (hit) { state.selected[id] = true; }
  });
  ui.paint();
}
function hook3d(v, ui) {
  var down = null;
  function page(ev) { var f = $("view").getBoundingClientRect(); return [ev.clientX + f.left, ev.clientY + f.top]; }
  // Alt + drag: a lasso (in the capture phase, before the viewer turns the view)
  v.canvas.addEventListener("pointerdown", function (ev) {
    if (!ev.altKey) { return; }
    ev.stopImmediatePropagation();
    ev.preventDefault();
    var p = page(ev);
    lassoStart(p[0], p[1], ev.shiftKey, function (poly, add) { if (!small(poly)) { lasso3d(v, poly, add, ui); } });
  }, true);
  v.canvas.addEventListener("pointermove", function (ev) {
    if (!lassoActive()) { return; }
    ev.stopImmediatePropagation();
    var p = page(ev);
    lassoMove(p[0], p[1]);
  }, true);
  v.canvas.addEventListener("pointerup", function (ev) {
    if (!lassoActive()) { return; }
    ev.stopImmediatePropagation();
    lassoEnd();
  }, true);
  v.canvas.addEventListener("pointerdown", function (ev) { down = {x: ev.clientX, y: ev.clientY}; });
  v.canvas.addEventListener("pointerup", function (ev) {
    if (down && Math.abs(ev.clientX - down.x) + Math.abs(ev.clientY - down.y) < 4) {
      var r = v.canvas.getBoundingClientRect();
      ui.select(pick3d(v, ev.clientX - r.left, ev.clientY - r.top), ev.shiftKey);
    }
    down = null;
  });
  v.canvas.addEventListener("pointermove", function (ev) {
    if (ev.buttons) { return; }
    var r = v.canvas.getBoundingClientRect();
    var id = pick3d(v, ev.clientX - r.left, ev.clientY - r.top);
    if (id !== state.hovered) { state.hovered = id; ui.paint(); }
  });
  v.canvas.ownerDocument.addEventListener("keydown", ui.keys);
}
