// stoneline studio: the settings panel, as the options of POST /api/jobs and /api/jobs/{id}/options.
import {$} from "./state.js";

export function options() {
  var o = {sigma: parseFloat($("sigma").value), min_length: parseFloat($("min_length").value),
           smooth: parseInt($("smooth").value, 10), paper: $("paper").value, shading: $("shading").value,
           section: $("section").value || "auto", relief: $("relief").value,
           vessel: $("vessel").checked, profile_side: $("profile_side").value, vessel_fill: $("vessel_fill").value,
           unroll: $("unroll").value};
  if ($("seam").value.trim()) { o.seam = parseFloat($("seam").value.trim()); }
  var views = [];
  $("views").querySelectorAll("input:checked").forEach(function (b) { views.push(b.value); });
  o.views = views.join(",") || "front";
  if ($("scale").value.trim()) { o.scale = $("scale").value.trim(); }
  if ($("pen").value.trim()) { o.pen = $("pen").value.trim(); }
  return o;
}

var pendingRun = null;  // the timer of a slider's rerun

// The sliders rerun once they rest, "Apply settings" at once: apply() sends options().
export function initSettings(apply) {
  ["sigma", "min_length", "smooth"].forEach(function (id) {
    $(id).addEventListener("input", function () {
      $(id + "-out").textContent = $(id).value;
      if (pendingRun) { clearTimeout(pendingRun); }
      pendingRun = setTimeout(apply, 300);  // a slider reruns once it rests
    });
  });
  $("apply").addEventListener("click", apply);
  $("by-kind").addEventListener("change", function () { $("sheet").classList.toggle("by-kind", $("by-kind").checked); });
}
