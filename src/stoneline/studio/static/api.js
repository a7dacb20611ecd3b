// stoneline studio: every request to this server's /api (docs/studio.md). No other network.

// A JSON request; resolves with the answer (JSON or text), rejects with the server's {"error": ...}.
export function api(method, url, body) {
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

function jobUrl(job, tail) { return "/api/jobs/" + job + (tail || ""); }

export function catalogues() { return api("GET", "/api/catalogues"); }
export function listFiles(dir) { return api("GET", "/api/files" + (dir ? "?dir=" + encodeURIComponent(dir) : "")); }
export function createJob(body) { return api("POST", "/api/jobs", body); }
export function allJobs() { return api("GET", "/api/jobs"); }
export function jobStatus(job) { return api("GET", jobUrl(job)); }
export function jobLines(job) { return api("GET", jobUrl(job, "/lines")); }
export function sheetSvg(job) { return fetch(jobUrl(job, "/sheet.svg")).then(function (r) { return r.text(); }); }
export function postEdits(job, change) { return api("POST", jobUrl(job, "/edits"), change); }
export function setOptions(job, options) { return api("POST", jobUrl(job, "/options"), {options: options}); }
export function cancelJob(job) { return api("POST", jobUrl(job, "/cancel")); }
export function exportJob(job, folder) { return api("POST", jobUrl(job, "/export"), {folder: folder}); }
export function viewerUrl(job) { return jobUrl(job, "/viewer.html"); }
export function fileUrl(job, name) { return jobUrl(job, "/files/" + name); }

// The file's bytes as the body; resolves with {"id": ...} of the new job.
export function upload(file) {
  return fetch("/api/upload?name=" + encodeURIComponent(file.name), {method: "POST", body: file}).then(function (r) {
    return r.json().then(function (d) { if (!r.ok) { throw new Error(d.error); } return d; });
  });
}
