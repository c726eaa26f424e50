// ESLint for the dashboard's ES modules (frontend/js), run by `make lint` from the repository's
// root: `tools/eslint/node_modules/.bin/eslint --config tools/eslint/eslint.config.js frontend/js`.
// The modules run in the browser as they are (no build step, ARCHITECTURE.md), so the globals are
// the browser's and nothing else: a name that is not declared, imported or a browser global is a bug.

import js from "@eslint/js";
import globals from "globals";

export default [
  js.configs.recommended,
  {
    files: ["frontend/js/**/*.js"],
    languageOptions: {
      ecmaVersion: 2022,
      sourceType: "module",
      globals: { ...globals.browser },
    },
    linterOptions: { reportUnusedDisableDirectives: "error" },
    rules: {
      // rules beyond the recommended set that catch real bugs
      "no-unused-vars": ["error", { args: "after-used", caughtErrors: "none" }],
      eqeqeq: ["error", "always", { null: "ignore" }], // `x == null`: null or undefined, on purpose
      "no-undef": "error",
      "no-shadow": ["error", { builtinGlobals: false }],
      // a name used before its declaration in the same scope throws (TDZ); closures that run later may
      "no-use-before-define": ["error", { functions: false, classes: true, variables: false }],
      "no-var": "error",
      "prefer-const": "error",
      "no-implicit-globals": "error",
      "no-self-compare": "error",
      "no-template-curly-in-string": "error",
      "no-unmodified-loop-condition": "error",
      "no-unreachable-loop": "error",
      "no-constructor-return": "error",
      "no-promise-executor-return": "error",
      "array-callback-return": "error",
      "no-return-assign": "error",
      "no-eval": "error",
      "no-implied-eval": "error",
      "no-new-func": "error",
      // the dashboard writes text only (dom.js); markup from strings would bypass it
      "no-restricted-properties": ["error",
        { property: "innerHTML", message: "dom.js builds elements; text only (ARCHITECTURE.md)" },
        { property: "outerHTML", message: "dom.js builds elements; text only (ARCHITECTURE.md)" },
        { property: "insertAdjacentHTML", message: "dom.js builds elements; text only (ARCHITECTURE.md)" }],
    },
  },
  {
    // api.js is the only module that talks to /api/v1 (ARCHITECTURE.md): no other module
    // requests anything or spells an API address (links take theirs from api.js too)
    files: ["frontend/js/**/*.js"],
    ignores: ["frontend/js/api.js"],
    rules: {
      "no-restricted-globals": ["error",
        ...["fetch", "XMLHttpRequest", "EventSource", "WebSocket"].map((name) => ({
          name, message: "only api.js calls the API (ARCHITECTURE.md)" }))],
      "no-restricted-syntax": ["error",
        { selector: "Literal[value=/\\/api\\/v1/]", message: "API addresses come from api.js (ARCHITECTURE.md)" },
        { selector: "TemplateElement[value.raw=/\\/api\\/v1/]", message: "API addresses come from api.js (ARCHITECTURE.md)" }],
    },
  },
];
