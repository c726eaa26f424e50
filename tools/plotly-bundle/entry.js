'use strict';
// exotune's partial Plotly.js bundle: the core (scatter with fills, shapes, annotations,
// hover, zoom, the mode bar) and the heatmap trace: what the dashboard draws, nothing else.
var Plotly = require('plotly.js/lib/core');

Plotly.register([require('plotly.js/lib/heatmap')]);

module.exports = Plotly;
