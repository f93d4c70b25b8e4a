import { api, retryWhenBusy, type User } from "../api";
import { field, h, showError, statusBox, handler } from "../ui";

export function loginPage(root: HTMLElement, query: URLSearchParams, onLogin: (m: User) => void): void {
  const name = h("input", { name: "name", autocomplete: "username", required: true, autocapitalize: "off" });
  const password = h("input", { name: "password", type: "password", autocomplete: "current-password", required: true });
  const status = statusBox();
  const form = h(
    "form",
    { class: "card narrow", "aria-labelledby": "login-title" },
    h("h1", { id: "login-title" }, "Log in"),
    h("p", {}, "Use the name and password your instructor gave you."),
    field("Name", name),
    field("Password", password),
    h("button", { type: "submit" }, "Log in"),
    status,
  );
  form.addEventListener("submit", handler(async (e) => {
    e.preventDefault();
    status.textContent = "Logging in…";
    status.className = "status";
    try {
      // Password checks run a few at a time: when a whole class logs in at once
      // the server asks some to come back (503, Retry-After), and the page does.
      const creds = { name: name.value.trim(), password: password.value };
      const { user } = await retryWhenBusy(
        () => api<{ user: User }>("POST", "/api/login", creds),
        (s) => {
          status.textContent = `The lab is busy with other logins; trying again in ${s} s…`;
        },
      );
      onLogin(user);
      location.hash = `#${query.get("next") || "/"}`;
    } catch (err) {
      showError(status, err);
      password.select();
    }
  }));
  root.append(form);
  name.focus();
}

