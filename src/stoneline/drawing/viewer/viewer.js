(function () {
"use strict";
var header = JSON.parse(document.getElementById("stoneline-header").textContent);
window.stonelineHeader = header;

function showMessage(text) {
  var m = document.getElementById("message");
  m.textContent = text;
  m.hidden = false;
}
function fail(text) {
  showMessage(text);
  window.stonelineError = text;
  document.documentElement.setAttribute("data-stoneline-error", text);
  window.stonelineReady = true;
}
function bytesOf(id) {
  var el = document.getElementById(id);
  if (!el) { return new Uint8Array(0); }
  var s = atob(el.textContent.replace(/\s+/g, ""));
  var n = s.length, u = new Uint8Array(n);
  for (var i = 0; i < n; i++) { u[i] = s.charCodeAt(i); }
  return u;
}

if (new Uint8Array(new Uint16Array([1]).buffer)[0] !== 1) {
  fail("This viewer needs a little-endian machine; the data cannot be shown here.");
  return;
}
var canvas = document.getElementById("view");
var gl = null;
try {
  var opts = {antialias: true, alpha: false, preserveDrawingBuffer: true};
  gl = canvas.getContext("webgl", opts) || canvas.getContext("experimental-webgl", opts);
} catch (e) { gl = null; }
if (!gl) {
  fail("WebGL is not available in this browser (or it is switched off), so the 3D view " +
       "cannot be drawn. Try another browser, or enable hardware acceleration / WebGL. " +
       "The file holds " + header.points.count.toLocaleString("en") + " points and " +
       (header.lines.ridge.polylines + header.lines.valley.polylines +
        header.lines.boundary.polylines).toLocaleString("en") +
       " feature lines.");
  return;
}

var pts = new Float32Array(bytesOf("stoneline-points").buffer);
var cols = header.points.colors ? bytesOf("stoneline-colors") : null;
var segs = new Float32Array(bytesOf("stoneline-lines").buffer);
var nPts = header.points.count;
if (pts.length !== 3 * nPts || segs.length !== 3 * header.buffers.lines.shape[0] ||
    (cols && cols.length !== 3 * nPts)) {
  fail("The data embedded in this file are damaged (buffer sizes do not match the header).");
  return;
}

// ---------------------------------------------------------------- GL setup
var VS = [
  "attribute vec3 a_pos;",
  "attribute vec3 a_col;",
  "uniform mat4 u_view;",
  "uniform mat4 u_proj;",
  "uniform float u_size;",
  "uniform float u_pull;",
  "uniform vec3 u_shade;",  // (depth of the cloud's front, 1 / its depth range, strength)
  "varying vec3 v_col;",
  "void main() {",
  "  vec4 p = u_view * vec4(a_pos, 1.0);",
  "  float L = length(p.xyz);",
  // pull toward the eye along the viewing ray: same pixel, nearer depth
  "  if (u_pull > 0.0 && L > 0.0) { p.xyz *= max(L - u_pull, 0.5 * L) / L; }",
  "  gl_Position = u_proj * p;",
  "  gl_PointSize = u_size;",
  "  float t = clamp((-p.z - u_shade.x) * u_shade.y, 0.0, 1.0);",
  "  v_col = min(a_col * (1.0 - u_shade.z * (1.0 - t)), vec3(1.0));",
  "}"
].join("\n");
var FS = [
  "precision mediump float;",
  "varying vec3 v_col;",
  "uniform float u_round;",
  "void main() {",
  "  if (u_round > 0.5) {",
  "    vec2 d = gl_PointCoord - vec2(0.5);",
  "    if (dot(d, d) > 0.25) { discard; }",
  "  }",
  "  gl_FragColor = vec4(v_col, 1.0);",
  "}"
].join("\n");

function compile(type, src) {
  var s = gl.createShader(type);
  gl.shaderSource(s, src);
  gl.compileShader(s);
  if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) { throw new Error(gl.getShaderInfoLog(s)); }
  return s;
}
var prog;
try {
  prog = gl.createProgram();
  gl.attachShader(prog, compile(gl.VERTEX_SHADER, VS));
  gl.attachShader(prog, compile(gl.FRAGMENT_SHADER, FS));
  gl.bindAttribLocation(prog, 0, "a_pos");
  gl.bindAttribLocation(prog, 1, "a_col");
  gl.linkProgram(prog);
  if (!gl.getProgramParameter(prog, gl.LINK_STATUS)) { throw new Error(gl.getProgramInfoLog(prog)); }
} catch (e) {
  fail("WebGL could not compile the viewer's shaders: " + e.message);
  return;
}
var U = {};
["u_view", "u_proj", "u_size", "u_pull", "u_round", "u_shade"].forEach(function (k) { U[k] = gl.getUniformLocation(prog, k); });

function makeBuffer(data) {
  var b = gl.createBuffer();
  gl.bindBuffer(gl.ARRAY_BUFFER, b);
  gl.bufferData(gl.ARRAY_BUFFER, data, gl.STATIC_DRAW);
  return b;
}
var ptBuf = makeBuffer(pts);
var colBuf = cols ? makeBuffer(cols) : null;
var segBuf = segs.length ? makeBuffer(segs) : null;
var sizeRange = gl.getParameter(gl.ALIASED_POINT_SIZE_RANGE) || [1, 64];

function rgb(c) { return [c[0] / 255, c[1] / 255, c[2] / 255]; }
var COLORS = {points: rgb(header.colors.points), ridge: rgb(header.colors.ridge),
              valley: rgb(header.colors.valley), boundary: rgb(header.colors.boundary)};
var KINDS = ["ridge", "valley", "boundary"];

// ---------------------------------------------------------------- camera
var R = header.radius > 0 ? header.radius : 1;
var FOV = 35 * Math.PI / 180;
var UPS = {  // right, forward, up (right-handed: right x forward = up)
  z: [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
  y: [[1, 0, 0], [0, 0, -1], [0, 1, 0]],
  x: [[0, 1, 0], [0, 0, 1], [1, 0, 0]]
};
var cam = {yaw: 0, pitch: 0, dist: 1, target: [0, 0, 0], up: "z", right: [1, 0, 0], camUp: [0, 0, 1]};

function sub3(a, b) { return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]; }
function dot3(a, b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
function cross3(a, b) { return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]; }
function norm3(a) { var l = Math.sqrt(dot3(a, a)) || 1; return [a[0] / l, a[1] / l, a[2] / l]; }

function aspect() { return canvas.width / Math.max(canvas.height, 1); }
function resetView() {
  resize();
  cam.yaw = 0.45;
  cam.pitch = 0.3;
  cam.target = [0, 0, 0];
  var half = Math.min(FOV, 2 * Math.atan(Math.tan(FOV / 2) * aspect())) / 2;
  cam.dist = 1.08 * R / Math.sin(half);
  requestDraw();
}
function eye() {
  var B = UPS[cam.up], cp = Math.cos(cam.pitch), sp = Math.sin(cam.pitch);
  var a = Math.sin(cam.yaw) * cp, b = -Math.cos(cam.yaw) * cp;
  return [0, 1, 2].map(function (i) {
    return cam.target[i] + cam.dist * (a * B[0][i] + b * B[1][i] + sp * B[2][i]);
  });
}
function lookAt(e, t, up) {
  var f = norm3(sub3(t, e));
  var s = norm3(cross3(f, up));
  var u = cross3(s, f);
  cam.right = s;
  cam.camUp = u;
  return new Float32Array([s[0], u[0], -f[0], 0, s[1], u[1], -f[1], 0, s[2], u[2], -f[2], 0,
                           -dot3(s, e), -dot3(u, e), dot3(f, e), 1]);
}
function perspective(fovy, asp, near, far) {
  var f = 1 / Math.tan(fovy / 2), nf = 1 / (near - far);
  return new Float32Array([f / asp, 0, 0, 0, 0, f, 0, 0, 0, 0, (far + near) * nf, -1,
                           0, 0, 2 * far * near * nf, 0]);
}

// ---------------------------------------------------------------- drawing
var show = {points: true, ridge: true, valley: true, boundary: true, shade: true};
var sizeInput = document.getElementById("size");
var sizeOut = document.getElementById("size-out");
var pointSize = parseFloat(sizeInput.value) || header.point_size;

function resize() {
  var dpr = window.devicePixelRatio || 1;
  var w = Math.max(1, Math.round((canvas.clientWidth || window.innerWidth) * dpr));
  var h = Math.max(1, Math.round((canvas.clientHeight || window.innerHeight) * dpr));
  if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
}

var overlay = null;  // {buf, count, color}: segments drawn over everything (a page embedding this one sets them)
var last = {view: null, proj: null};
function draw() {
  pending = false;
  resize();
  var e = eye();
  var view = lookAt(e, cam.target, UPS[cam.up][2]);
  var de = Math.sqrt(dot3(e, e));           // eye to the cloud's centre (the origin)
  var near = Math.max(de - 1.5 * R, 1e-3 * R), far = de + 1.5 * R;
  var proj = perspective(FOV, aspect(), near, far);
  last.view = view;
  last.proj = proj;

  gl.viewport(0, 0, canvas.width, canvas.height);
  gl.clearColor(0.98, 0.98, 0.973, 1);
  gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
  gl.enable(gl.DEPTH_TEST);
  gl.depthFunc(gl.LEQUAL);
  gl.useProgram(prog);
  gl.uniformMatrix4fv(U.u_view, false, view);
  gl.uniformMatrix4fv(U.u_proj, false, proj);
  gl.enableVertexAttribArray(0);

  if (show.points && nPts > 0) {
    var dpr = window.devicePixelRatio || 1;
    var px = Math.min(Math.max(pointSize * dpr, sizeRange[0]), sizeRange[1]);
    gl.bindBuffer(gl.ARRAY_BUFFER, ptBuf);
    gl.vertexAttribPointer(0, 3, gl.FLOAT, false, 0, 0);
    if (colBuf) {
      gl.bindBuffer(gl.ARRAY_BUFFER, colBuf);
      gl.enableVertexAttribArray(1);
      gl.vertexAttribPointer(1, 3, gl.UNSIGNED_BYTE, true, 0, 0);
    } else {
      gl.disableVertexAttribArray(1);
      gl.vertexAttrib3f(1, COLORS.points[0], COLORS.points[1], COLORS.points[2]);
    }
    gl.uniform1f(U.u_size, px);
    gl.uniform1f(U.u_pull, 0);
    gl.uniform1f(U.u_round, px >= 3 ? 1 : 0);
    // depth cue: the nearest points up to 35 % darker, the farthest as given
    gl.uniform3f(U.u_shade, de - R, 1 / (2 * R), show.shade ? 0.35 : 0);
    gl.drawArrays(gl.POINTS, 0, nPts);
  }
  if (segBuf) {
    gl.bindBuffer(gl.ARRAY_BUFFER, segBuf);
    gl.vertexAttribPointer(0, 3, gl.FLOAT, false, 0, 0);
    gl.disableVertexAttribArray(1);
    gl.uniform1f(U.u_size, 1);
    gl.uniform1f(U.u_pull, 0.005 * R);
    gl.uniform1f(U.u_round, 0);
    gl.uniform3f(U.u_shade, 0, 0, 0);
    KINDS.forEach(function (k) {
      var lay = header.lines[k];
      if (!show[k] || lay.segments === 0) { return; }
      var c = COLORS[k];
      gl.vertexAttrib3f(1, c[0], c[1], c[2]);
      gl.drawArrays(gl.LINES, lay.first, 2 * lay.segments);
    });
  }
  if (overlay && overlay.count > 0) {
    gl.disable(gl.DEPTH_TEST);
    gl.bindBuffer(gl.ARRAY_BUFFER, overlay.buf);
    gl.vertexAttribPointer(0, 3, gl.FLOAT, false, 0, 0);
    gl.disableVertexAttribArray(1);
    gl.uniform1f(U.u_pull, 0);
    gl.uniform3f(U.u_shade, 0, 0, 0);
    gl.vertexAttrib3f(1, overlay.color[0], overlay.color[1], overlay.color[2]);
    gl.drawArrays(gl.LINES, 0, overlay.count);
    gl.enable(gl.DEPTH_TEST);
  }
}
// For a page that embeds this viewer (stoneline studio): replace the lines (segment vertex pairs relative
// to header.center, grouped by kind as in the file), draw segments over everything, and project a point
// to the canvas's CSS pixels.
function setLines(data, layers) {
  if (segBuf) { gl.deleteBuffer(segBuf); }
  segBuf = data.length ? makeBuffer(data) : null;
  KINDS.forEach(function (k) {
    var lay = header.lines[k] = layers[k] || {first: 0, segments: 0, polylines: 0, vertices: 0};
    var el = document.getElementById("count-" + k);
    if (el && lay.vertices !== undefined) {
      el.textContent = lay.polylines.toLocaleString("en") + (lay.polylines === 1 ? " line, " : " lines, ") +
        lay.vertices.toLocaleString("en") + " vertices";
    }
  });
  requestDraw();
}
function setOverlay(data, color) {
  if (overlay) { gl.deleteBuffer(overlay.buf); }
  overlay = data && data.length ? {buf: makeBuffer(data), count: data.length / 3, color: color || [1, 0.6, 0]} : null;
  requestDraw();
}
function project(p) {
  if (!last.view) { return null; }
  var v = last.view, q = last.proj, c = [0, 0, 0, 0], o = [0, 0, 0, 0];
  for (var i = 0; i < 4; i++) { c[i] = v[i] * p[0] + v[4 + i] * p[1] + v[8 + i] * p[2] + v[12 + i]; }
  for (i = 0; i < 4; i++) { o[i] = q[i] * c[0] + q[4 + i] * c[1] + q[8 + i] * c[2] + q[12 + i] * c[3]; }
  if (o[3] <= 0) { return null; }
  return [(o[0] / o[3] + 1) / 2 * canvas.clientWidth, (1 - o[1] / o[3]) / 2 * canvas.clientHeight];
}
var pending = false;
function requestDraw() {
  if (pending) { return; }
  pending = true;
  window.requestAnimationFrame(draw);
}

// ---------------------------------------------------------------- controls
["points", "shade"].concat(KINDS).forEach(function (k) {
  var box = document.getElementById("show-" + k);
  box.addEventListener("change", function () { show[k] = box.checked; requestDraw(); });
  show[k] = box.checked;
});
sizeInput.addEventListener("input", function () {
  pointSize = parseFloat(sizeInput.value) || 1;
  sizeOut.textContent = sizeInput.value;
  requestDraw();
});
var upSelect = document.getElementById("up");
upSelect.addEventListener("change", function () { cam.up = upSelect.value; resetView(); });
cam.up = upSelect.value in UPS ? upSelect.value : "z";
document.getElementById("reset").addEventListener("click", resetView);
canvas.addEventListener("dblclick", function (ev) { ev.preventDefault(); resetView(); });
canvas.addEventListener("contextmenu", function (ev) { ev.preventDefault(); });

var pointers = {};
var mode = null;
function pointerList() { return Object.keys(pointers).map(function (k) { return pointers[k]; }); }
function pan(dx, dy) {
  var k = 2 * cam.dist * Math.tan(FOV / 2) / Math.max(canvas.clientHeight || canvas.height, 1);
  for (var i = 0; i < 3; i++) { cam.target[i] += (-dx * cam.right[i] + dy * cam.camUp[i]) * k; }
}
function zoom(factor) { cam.dist = Math.min(Math.max(cam.dist * factor, 1e-3 * R), 1e3 * R); }
function pinchState() {
  var p = pointerList();
  var dx = p[1].x - p[0].x, dy = p[1].y - p[0].y;
  return {d: Math.sqrt(dx * dx + dy * dy) || 1, x: (p[0].x + p[1].x) / 2, y: (p[0].y + p[1].y) / 2};
}
var pinch = null;
canvas.addEventListener("pointerdown", function (ev) {
  try { canvas.setPointerCapture(ev.pointerId); } catch (e) { /* ignore */ }
  pointers[ev.pointerId] = {x: ev.clientX, y: ev.clientY};
  var n = pointerList().length;
  if (n >= 2) { mode = "pinch"; pinch = pinchState(); }
  else { mode = (ev.button === 1 || ev.button === 2 || ev.shiftKey) ? "pan" : "orbit"; }
  ev.preventDefault();
});
canvas.addEventListener("pointermove", function (ev) {
  var p = pointers[ev.pointerId];
  if (!p) { return; }
  var dx = ev.clientX - p.x, dy = ev.clientY - p.y;
  p.x = ev.clientX; p.y = ev.clientY;
  if (mode === "orbit") {
    cam.yaw -= dx * 0.008;
    cam.pitch = Math.min(Math.max(cam.pitch + dy * 0.008, -1.5697), 1.5697);
  } else if (mode === "pan") {
    pan(dx, dy);
  } else if (mode === "pinch" && pointerList().length >= 2) {
    var s = pinchState();
    zoom(pinch.d / s.d);
    pan(s.x - pinch.x, s.y - pinch.y);
    pinch = s;
  }
  requestDraw();
});
function pointerEnd(ev) {
  delete pointers[ev.pointerId];
  var n = pointerList().length;
  if (n === 0) { mode = null; } else if (n === 1) { mode = "orbit"; } else { pinch = pinchState(); }
}
canvas.addEventListener("pointerup", pointerEnd);
canvas.addEventListener("pointercancel", pointerEnd);
canvas.addEventListener("wheel", function (ev) {
  ev.preventDefault();
  var unit = ev.deltaMode === 1 ? 0.05 : (ev.deltaMode === 2 ? 1 : 0.0015);
  zoom(Math.exp(Math.max(Math.min(ev.deltaY * unit, 1), -1)));
  requestDraw();
}, {passive: false});
window.addEventListener("resize", requestDraw);
canvas.addEventListener("webglcontextlost", function (ev) {
  ev.preventDefault();
  showMessage("The WebGL context was lost; reload the page to see the view again.");
});

window.stonelineViewer = {header: header, camera: cam, resetView: resetView, draw: draw, show: show,
                          setLines: setLines, setOverlay: setOverlay, project: project, canvas: canvas};
resetView();
draw();              // one frame right away, so that a screenshot catches it
window.stonelineReady = true;
document.documentElement.setAttribute("data-stoneline-ready", "1");
})();
