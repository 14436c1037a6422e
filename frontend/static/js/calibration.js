// Calibration page: dose-response curves (failure rate with Wilson bars, internal force) of
// the curves the server grouped from finished calibrate_grasp jobs (app/routes/calibration.py).
"use strict";

// Below the x axis title, not over it: several curves (jobs x families) wrap into rows.
const LEGEND = { orientation: "h", y: -0.3, yanchor: "top" };

document.addEventListener("DOMContentLoaded", () => {
  const curves = JSON.parse(pageData().curves || "[]");
  if (!curves.length) return;
  const fail = curves.map((c) => ({
    name: c.name, x: c.x, y: c.fail, mode: "lines+markers", type: "scatter",
    error_y: {
      type: "data", symmetric: false,
      array: c.high.map((h, i) => h - c.fail[i]), arrayminus: c.fail.map((f, i) => f - c.low[i]),
    },
    text: c.theta.map((t) => `${t} deg`),
  }));
  Plotly.newPlot("fail-plot", fail, {
    title: { text: "failure rate (95% Wilson)" },
    xaxis: { title: { text: "offset (cm; rotation 2 deg/cm)" } },
    yaxis: { title: { text: "failures / carries" }, range: [-0.02, 1.02] }, margin: { t: 40, b: 110 },
    legend: LEGEND, showlegend: true,
  }, { displaylogo: false, responsive: true });
  const force = curves.map((c) => ({
    name: c.name, x: c.x, y: c.force, mode: "lines+markers", type: "scatter",
  }));
  Plotly.newPlot("force-plot", force, {
    title: { text: "internal force while carried" }, xaxis: { title: { text: "offset (cm)" } },
    yaxis: { title: { text: "mean |f_int| (N)" }, rangemode: "tozero" }, margin: { t: 40, b: 110 },
    legend: LEGEND, showlegend: true,
  }, { displaylogo: false, responsive: true });
});
