// stoneline studio: the page's entry module (index.html loads it as <script type="module">).
// Plain JavaScript, no library, no network beyond this server's /api. The modules:
//   state.js  the one state object      api.js    the requests to /api
//   sheet.js  the sheet (2D)            view3d.js the 3D view (viewer.html, docs/viewer.md)
//   lasso.js  the lasso of both views   edits.js  edits, undo, redo, keys
//   settings.js the settings panel      studio.js jobs, selection, buttons, start (this file)
import {$, chosen, resetJob, say, state} from "./state.js";
import * as api from "./api.js";
import {initLasso} from "./lasso.js";
import {initSheet, paintSheet, showSheet} from "./sheet.js";
import {loadViewer, overlay3d, update3d} from "./view3d.js";
import {initEdits, keys, updateButtons} from "./edits.js";
import {initSettings, options} from "./settings.js";

// ------------------------------------------------------------------ files and jobs
function listFiles(dir) {
  api.listFiles(dir).then(function (l) {
    var sel = $("file");
    l.files.forEach(function (f) {
      var o = document.createElement("option");
      o.value = f.path; o.textContent = f.path + " (" + (f.size / 1e6).toFixed(1) + " MB)";
      sel.appendChild(o);
    });
    l.folders.slice(0, 20).forEach(function (d) { listFiles(d); });
  }).catch(function (e) { say(e.message); });
}
// the finds of the catalogues under the root: one opens its scan, and Export goes to its folder
function listFinds() {
  api.catalogues().then(function (cats) {
    var sel = $("find");
    while (sel.options.length > 1) { sel.remove(1); }
    cats.forEach(function (c) {
      c.finds.forEach(function (f) {
        var o = document.createElement("option");
        o.value = JSON.stringify(f);
        o.disabled = !f.scan;
        o.textContent = c.folder + ": " + f.file + " (" + f.status + (f.edited ? ", edited" : "") + ")";
        sel.appendChild(o);
      });
    });
  }).catch(function (e) { say(e.message); });
}
function openFind() {
  if (!$("find").value) { return; }
  var f = JSON.parse($("find").value);
  $("folder").value = f.folder;
  var o = options();
  if (f.units) { o.units = f.units; }
  openJob({path: f.scan, options: o});
}
function openJob(body) {
  say("");
  api.createJob(body).then(function (r) { attach(r.id); }).catch(function (e) { say(e.message); });
}
function attach(id) {
  resetJob(id);
  location.hash = "job=" + id;
  poll();
}
function poll() {
  if (state.polling) { clearTimeout(state.polling); }
  if (!state.job) { return; }
  api.jobStatus(state.job).then(function (st) {
    state.status = st;
    $("progress").value = st.progress;
    $("stage").textContent = st.name + ": " + (st.state === "running" ? st.stage + "…" :
      st.state === "done" ? "done in " + st.seconds.toFixed(1) + " s" + (st.ran.length ? "" : " (cached)") :
      "stopped");
    $("cancel").disabled = st.state !== "running";
    $("export").disabled = st.state !== "done";
    if (st.state === "error") { say(st.error); }
    if (st.state === "done" && st.version !== state.shownVersion) { refresh(st.version); }
    state.polling = setTimeout(poll, st.state === "running" ? 200 : 1500);
  }).catch(function (e) { say(e.message); state.polling = setTimeout(poll, 3000); });
}
function refresh(version) {
  state.shownVersion = version;
  Promise.all([api.jobLines(state.job), api.sheetSvg(state.job)]).then(function (res) {
    state.lines = {}; state.order = [];
    res[0].forEach(function (ln) { state.lines[ln.id] = ln; state.order.push(ln.id); });
    Object.keys(state.selected).forEach(function (id) { if (!state.lines[id]) { delete state.selected[id]; } });
    showSheet(res[1]);
    paint();
    if (!state.viewerLoaded) { loadViewer(ui); } else { update3d(); }
    updateButtons();
  }).catch(function (e) { say(e.message); });
}

// ------------------------------------------------------------------ the selection, shown in both views
function paint() {
  paintSheet();
  overlay3d();
  var n = Object.keys(state.selected).length;
  $("selection").textContent = n ? n + " line" + (n > 1 ? "s" : "") + " selected" : "nothing selected";
  updateButtons();
}
function select(id, add) {
  if (!add) { state.selected = {}; }
  if (id) { if (add && state.selected[id]) { delete state.selected[id]; } else { state.selected[id] = true; } }
  paint();
}
// what the other modules call back
var ui = {select: select, paint: paint, keys: keys, poll: poll};

function applySettings() {
  if (!state.job) { return; }
  say("");
  api.setOptions(state.job, options()).then(function () { poll(); }).catch(function (e) { say(e.message); });
}

// ------------------------------------------------------------------ buttons
function exportFiles() {
  api.exportJob(state.job, $("folder").value).then(function (r) {
    $("files").innerHTML = "";
    $("files").appendChild(document.createTextNode("Written to " + r.folder + ": "));
    r.files.forEach(function (name) {
      var a = document.createElement("a");
      a.href = api.fileUrl(state.job, name);
      a.textContent = name;
      if (["drawing.svg", "drawing.pdf", "drawing.dxf", "drawing.png", "lines.ply", "edits.json"].indexOf(name) >= 0) {
        $("files").appendChild(a);
        $("files").appendChild(document.createTextNode(" "));
      }
    });
    if (r.catalogue_row) {  // a catalogue's find: its row now counts the corrected lines
      $("files").appendChild(document.createTextNode(" — its catalogue row: " + r.catalogue_row.lines + " lines"));
      listFinds();
    }
  }).catch(function (e) { say(e.message); });
}
function initButtons() {
  $("open").addEventListener("click", function () {
    if ($("file").value) { openJob({path: $("file").value, options: options()}); }
  });
  $("demo").addEventListener("click", function () { openJob({path: "@demo", options: options()}); });
  $("upload").addEventListener("change", function () {
    var f = $("upload").files[0];
    if (!f) { return; }
    say("uploading " + f.name + "…");
    api.upload(f).then(function (d) { say(""); attach(d.id); }).catch(function (e) { say(e.message); });
  });
  $("cancel").addEventListener("click", function () { api.cancelJob(state.job).then(poll); });
  $("export").addEventListener("click", exportFiles);
  $("find").addEventListener("change", openFind);
}

// ------------------------------------------------------------------ start: the job in the address, or the newest
initSheet(ui);
initLasso();
initEdits(ui);
initSettings(applySettings);
initButtons();
listFiles("");
listFinds();
var m = /job=([0-9a-f]+)/.exec(location.hash);
if (m) { attach(m[1]); } else {
  api.allJobs().then(function (all) { if (all.length) { attach(all[all.length - 1].id); } });
}
window.stonelineStudio = {state: function () {
  return {job: state.job, status: state.status, selected: chosen(), lines: state.order.length};
}, select: select};
