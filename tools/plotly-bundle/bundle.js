// Builds ../../frontend/vendor/plotly-exotune-<version>.min.js from the plotly.js sources
// pinned in package-lock.json, with the esbuild options of plotly.js's own build
// (esbuild-config.js of the package, less its stylesheet inliner: see noMapCSS): `npm ci && node bundle.js`. The output is
// byte-for-byte reproducible for a given lock file; frontend/vendor/README.md records
// its sha256, which tests/browser/test_static.py checks.
'use strict';
const fs = require('fs');
const path = require('path');
const esbuild = require('esbuild');
const { environmentPlugin } = require('esbuild-plugin-environment');

// The only stylesheet Plotly's sources import is maplibre-gl's, when a map trace registers
// (src/registry.js). No map trace is in this bundle, so it is left out; any other stylesheet
// fails the build rather than being dropped unnoticed.
const noMapCSS = {
  name: 'exotune-no-map-css',
  setup(build) {
    build.onLoad({ filter: /\.css$/ }, (args) => {
      if (!args.path.endsWith(path.join('maplibre-gl', 'dist', 'maplibre-gl.css'))) {
        return { errors: [{ text: `unexpected stylesheet ${args.path}` }] };
      }
      return { contents: '', loader: 'js' };
    });
  },
};

const version = require('plotly.js/package.json').version;
const vendor = path.resolve(__dirname, '..', '..', 'frontend', 'vendor');
const outfile = path.join(vendor, `plotly-exotune-${version}.min.js`);

esbuild
  .build({
    entryPoints: [path.join(__dirname, 'entry.js')],
    outfile,
    format: 'iife',
    globalName: 'Plotly',
    bundle: true,
    minify: true,
    sourcemap: false,
    plugins: [noMapCSS, environmentPlugin({ NODE_DEBUG: false })],
    alias: { regl: '@plotly/regl', stream: 'stream-browserify' },
    define: { global: 'window', 'define.amd': 'false' },
    target: 'es2016',
    banner: {
      js: `/**\n* plotly.js (exotune partial: scatter - minified) v${version}\n* Copyright 2012-2026, Plotly, Inc.\n* All rights reserved.\n* Licensed under the MIT license\n*/`,
    },
    legalComments: 'external',
    logLevel: 'info',
  })
  .then(() => {
    const legal = `${outfile}.LEGAL.txt`;
    if (fs.existsSync(legal)) fs.renameSync(legal, path.join(vendor, 'THIRD-PARTY-NOTICES.plotly.txt'));
  })
  .catch(() => process.exit(1));
