// Sign-in: POST /auth/login sets the session cookie; the CSRF token is kept by api.js.

import * as api from "../api.js";
import { h, replace } from "../dom.js";
import { errorBlock, field, pageHeader, setBusy } from "../ui.js";

export async function renderSignIn(main) {
  const user = h("input", { name: "username", autocomplete: "username", required: true, autocapitalize: "none", spellcheck: "false" });
  const pass = h("input", { name: "password", type: "password", autocomplete: "current-password", required: true });
  const submit = h("button", { type: "submit", class: "btn btn-primary" }, "Sign in");
  const problems = h("div", { "aria-live": "assertive" });
  const form = h("form", { class: "card signin", novalidate: true },
    pageHeader("Sign in"),
    h("p", { class: "muted" }, "exotune holds patient data. Sign in with your clinic account."),
    field("User name", user),
    field("Password", pass),
    problems,
    h("div", { class: "actions" }, submit));
  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    replace(problems);
    if (!user.value.trim() || !pass.value) {
      replace(problems, errorBlock("Enter your user name and password.", { errors: [] }));
      (user.value.trim() ? pass : user).focus();
      return;
    }
    setBusy(submit, true, "Signing in…");
    try {
      await api.login(user.value.trim(), pass.value);
      const me = await api.me();
      pass.value = "";
      window.dispatchEvent(new CustomEvent("exotune:signed-in", { detail: me }));
    } catch (err) {
      const title = err.status === 401 ? "Sign-in failed" : "Sign-in is not possible right now";
      replace(problems, errorBlock(title, err));
      pass.select();
      pass.focus();
    } finally {
      setBusy(submit, false);
    }
  });
  replace(main, h("div", { class: "center" }, form));
  user.focus();
}
