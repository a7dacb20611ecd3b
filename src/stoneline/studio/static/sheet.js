// stoneline studio: the sheet (2D), the job's sheet.svg with one path per line (data-line = its id).
import {$, state} from "./state.js";
import {inside, lassoStart, small} from "./lasso.js";

var NS = "https://stoneline.invalid/ns";  // replaced by the namespace the SVG declares
var drag = null;  // true while a lasso started in the sheet is drawn
var zoom = 1;

// Show sheet.svg's text; the caller paints the selection on it.
export function showSheet(text) {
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
}
function pathsOf(id) { return $("sheet").querySelectorAll('path[data-line="' + id + '"]'); }

// Mark state.selected and state.hovered in the sheet.
export function paintSheet() {
  $("sheet").querySelectorAll("path.hover, path.selected").forEach(function (p) {
    p.classList.remove("hover"); p.classList.remove("selected");
  });
  Object.keys(state.selected).forEach(function (id) { pathsOf(id).forEach(function (p) { p.classList.add("selected"); }); });
  if (state.hovered) { pathsOf(state.hovered).forEach(function (p) { p.classList.add("hover"); }); }
}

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

// The sheet's pointer and wheel handlers: hover, click, lasso, zoom. ui = {select(id, add), paint()}.
export function initSheet(ui) {
  $("sheet-pane").addEventListener("pointermove", function (ev) {
    if (drag) { return; }
    var id = lineNear(ev.clientX, ev.clientY);
    if (id !== state.hovered) { state.hovered = id; ui.paint(); }
  });
  $("sheet-pane").addEventListener("pointerdown", function (ev) {
    var id = lineNear(ev.clientX, ev.clientY);
    if (id) { ui.select(id, ev.shiftKey); return; }
    drag = true;
    lassoStart(ev.clientX, ev.clientY, ev.shiftKey, function (poly, add) {
      drag = null;
      if (small(poly)) { ui.select(null, add); return; }
      if (!add) { state.selected = {}; }
      $("sheet").querySelectorAll("path[data-line]").forEach(function (p) {  // a stroke with a point inside
        var L = p.getTotalLength(), m = p.getScreenCTM();
        for (var k = 0; k <= 16; k++) {
          var q = p.getPointAtLength(L * k / 16);
          if (inside(poly, m.a * q.x + m.c * q.y + m.e, m.b * q.x + m.d * q.y + m.f)) {
            state.selected[p.getAttribute("data-line")] = true;
            break;
          }
        }
      });
      ui.paint();
    });
  });
  $("sheet-pane").addEventListener("wheel", function (ev) {  // the sheet zooms about the pointer
    ev.preventDefault();
    var pane = $("sheet-pane"), r = pane.getBoundingClientRect();
    var fx = (ev.clientX - r.left + pane.scrollLeft) / zoom, fy = (ev.clientY - r.top + pane.scrollTop) / zoom;
    zoom = Math.min(Math.max(zoom * Math.exp(-Math.max(Math.min(ev.deltaY * 0.002, 0.5), -0.5)), 1), 16);
    $("sheet").style.width = (100 * zoom) + "%";
    pane.scrollLeft = fx * zoom - (ev.clientX - r.left);
    pane.scrollTop = fy * zoom - (ev.clientY - r.top);
  }, {passive: false});
}
