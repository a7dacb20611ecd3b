// stoneline studio: the edits (delete, restore, change kind), undo and redo, the keyboard, the edit buttons.
import {$, KINDS, chosen, say, state} from "./state.js";
import {postEdits} from "./api.js";

var ui = null;  // {select(id, add), poll()}, from initEdits

function send(change, inverse) {
  return postEdits(state.job, change).then(function () {
    state.undoStack.push({change: change, inverse: inverse});
    state.redoStack = [];
    ui.poll();
  }).catch(function (e) { say(e.message); });
}
export function removeSelected() {
  var ids = chosen().filter(function (id) { return !state.lines[id].removed; });
  if (ids.length) { send({remove: ids}, {restore: ids}); }
}
export function restoreSelected() {
  var ids = chosen().filter(function (id) { return state.lines[id].removed; });
  if (ids.length) { send({restore: ids}, {remove: ids}); }
}
export function retype(kind) {
  var ids = chosen().filter(function (id) { return state.lines[id].kind !== kind; });
  if (!ids.length) { return; }
  var to = {}, back = {};
  ids.forEach(function (id) { to[id] = kind; back[id] = state.lines[id].kind; });
  send({kind: to}, {kind: back});
}
function replay(from, to, key) {
  var op = from.pop();
  if (!op) { return; }
  postEdits(state.job, op[key]).then(function () { to.push(op); ui.poll(); updateButtons(); })
    .catch(function (e) { from.push(op); say(e.message); });
}
// state.redoStack is replaced by send(): read it when the undo or redo happens
export function undo() { replay(state.undoStack, state.redoStack, "inverse"); }
export function redo() { replay(state.redoStack, state.undoStack, "change"); }
export function updateButtons() {
  var ids = chosen(), lines = state.lines;
  var ready = state.status && state.status.state === "done";
  $("delete").disabled = !ready || !ids.some(function (id) { return !lines[id].removed; });
  $("restore").disabled = !ready || !ids.some(function (id) { return lines[id].removed; });
  KINDS.forEach(function (k) { $("to-" + k).disabled = !ready || !ids.length; });
  $("undo").disabled = !state.undoStack.length;
  $("redo").disabled = !state.redoStack.length;
}
// keydown, on the page and on the 3D view's page
export function keys(ev) {
  if (ev.target && /INPUT|SELECT|TEXTAREA/.test(ev.target.tagName)) { return; }
  var k = ev.key.toLowerCase();
  if (k === "delete" || k === "backspace") { removeSelected(); ev.preventDefault(); }
  else if ((ev.ctrlKey || ev.metaKey) && k === "z") { if (ev.shiftKey) { redo(); } else { undo(); } ev.preventDefault(); }
  else if ((ev.ctrlKey || ev.metaKey) && k === "y") { redo(); ev.preventDefault(); }
  else if (k === "r" && !ev.ctrlKey) { retype("ridge"); }
  else if (k === "v" && !ev.ctrlKey) { retype("valley"); }
  else if (k === "b" && !ev.ctrlKey) { retype("boundary"); }
  else if (k === "escape") { ui.select(null, false); }
}

export function initEdits(hooks) {
  ui = hooks;
  document.addEventListener("keydown", keys);
  $("delete").addEventListener("click", removeSelected);
  $("restore").addEventListener("click", restoreSelected);
  KINDS.forEach(function (k) { $("to-" + k).addEventListener("click", function () { retype(k); }); });
  $("undo").addEventListener("click", undo);
  $("redo").addEventListener("click", redo);
}
