'use strict';
// exotune's partial Plotly.js bundle: the core (scatter with fills, shapes, annotations,
// hover, zoom, the mode bar): what the dashboard draws with Plotly (the task view's traces,
// one subplot per pair, docs/adr/0021; the training curves; the policy view), nothing else.
// The task view's heatmap is drawn as SVG by frontend/js/charts.js (docs/adr/0013).
var Plotly = require('plotly.js/lib/core');

module.exports = Plotly;
