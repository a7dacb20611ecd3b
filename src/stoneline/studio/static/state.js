// stoneline studio: the page's one state object, and the small helpers every module shares.

export const KINDS = ["ridge", "valley", "boundary"];
export const $ = function (id) { return document.getElementById(id); };

// Everything the page remembers about the open job. Modules read and write it as state.x
// (never keep a copy of state.selected: select() replaces it).
export const state = {
  job: null,          // the open job's id
  status: null,       // its last GET /api/jobs/{id}
  lines: {},          // line id -> the line, from GET /api/jobs/{id}/lines
  order: [],          // the line ids, in the server's order
  selected: {},       // line id -> true
  hovered: null,      // the line under the pointer, in either view
  undoStack: [],      // {change, inverse}: the edits sent, newest last
  redoStack: [],
  shownVersion: -1,   // the job's version the sheet and the 3D view show
  viewerLoaded: false,
  polling: null       // the timer of the next poll
};

// A new job: nothing of the last one is kept.
export function resetJob(id) {
  state.job = id; state.lines = {}; state.order = []; state.selected = {}; state.undoStack = [];
  state.redoStack = []; state.shownVersion = -1;
  state.viewerLoaded = false;
}

export function say(text) { $("message").textContent = text || ""; }

// The selected lines that the job still has.
export function chosen() { return Object.keys(state.selected).filter(function (id) { return state.lines[id]; }); }
