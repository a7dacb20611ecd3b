// stoneline studio: the lasso (page pixels), drawn over both views.
import {$} from "./state.js";

var lasso = null;  // {pts, add, done} while a lasso is drawn

export function lassoActive() { return lasso !== null; }
export function lassoStart(x, y, add, done) { lasso = {pts: [[x, y]], add: add, done: done}; drawLasso(); }
export function lassoMove(x, y) { lasso.pts.push([x, y]); drawLasso(); }
export function lassoEnd() { var l = lasso; lasso = null; drawLasso(); l.done(l.pts, l.add); }
function drawLasso() {
  $("lasso").style.display = lasso ? "block" : "none";
  $("lasso-line").setAttribute("points", lasso ? lasso.pts.map(function (p) { return p.join(","); }).join(" ") : "");
}
// A lasso this small was a click.
export function small(poly) {
  var xs = poly.map(function (p) { return p[0]; }), ys = poly.map(function (p) { return p[1]; });
  return Math.max.apply(null, xs) - Math.min.apply(null, xs) < 3 && Math.max.apply(null, ys) - Math.min.apply(null, ys) < 3;
}
export function inside(poly, x, y) {  // even-odd rule
  var c = false;
  for (var i = 0, j = poly.length - 1; i < poly.length; j = i++) {
    var a = poly[i], b = poly[j];
    if ((a[1] > y) !== (b[1] > y) && x < (b[0] - a[0]) * (y - a[1]) / (b[1] - a[1]) + a[0]) { c = !c; }
  }
  return c;
}

// A lasso started in the sheet follows the pointer over the whole page.
export function initLasso() {
  window.addEventListener("pointermove", function (ev) { if (lasso) { lassoMove(ev.clientX, ev.clientY); } });
  window.addEventListener("pointerup", function () { if (lasso) { lassoEnd(); } });
}
