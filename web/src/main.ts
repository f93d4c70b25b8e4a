// The single-page shell: who is logged in, the navigation for their role,
// and a hash router (#/path) so every page has an address that survives a
// reload without any server-side routing.

import "./style.css";
import { api, ApiError, setBearer, type User } from "./api";
import { h, handler } from "./ui";
import { loginPage } from "./pages/login";
import { dashboardPage } from "./pages/dashboard";
import { submitPage } from "./pages/submit";
import { livePage } from "./pages/live";
import { resultsPage } from "./pages/results";
import { timetablePage } from "./pages/timetable";
import { assignmentsPage } from "./pages/assignments";
import { gradebookPage } from "./pages/gradebook";
import { peoplePage } from "./pages/people";
import { rigsPage } from "./pages/rigs";

export interface Ctx {
  me: User;
  params: Record<string, string>;
  query: URLSearchParams;
  /** Called when the page is left: close sockets, stop timers. */
  onLeave: (fn: () => void) => void;
}

type Page = (root: HTMLElement, ctx: Ctx) => void | Promise<void>;

interface Route {
  pattern: RegExp;
  keys: string[];
  page: Page;
  title: string;
  staff?: boolean;
}

function route(path: string, title: string, page: Page, staff = false): Route {
  const keys: string[] = [];
  const pattern = new RegExp(
    "^" + path.replace(/:(\w+)/g, (_m, k: string) => (keys.push(k), "([^/]+)")) + "$",
  );
  return { pattern, keys, page, title, staff };
}

const routes: Route[] = [
  route("/", "Dashboard", dashboardPage),
  route("/new", "New experiment", submitPage),
  route("/jobs/:id/live", "Live view", livePage),
  route("/jobs/:id", "Results", resultsPage),
  route("/rigs", "Rigs", rigsPage),
  route("/rigs/:rig/live", "Watch a rig", livePage),
  route("/timetable", "Rig timetable", timetablePage, true),
  route("/assignments", "Assignments", assignmentsPage, true),
  route("/gradebook", "Gradebook", gradebookPage, true),
  route("/people", "Students and courses", peoplePage, true),
];

let me: User | null = null;
let leaving: (() => void)[] = [];

function isStaff(m: User): boolean {
  return m.role === "instructor" || m.role === "admin";
}

function nav(m: User | null): HTMLElement {
  const link = (href: string, text: string) => h("a", { href: `#${href}` }, text);
  const items: HTMLElement[] = [];
  if (m) {
    items.push(link("/", "Dashboard"), link("/new", "New experiment"), link("/rigs", "Rigs"));
    if (isStaff(m)) {
      items.push(
        link("/timetable", "Timetable"),
        link("/assignments", "Assignments"),
        link("/gradebook", "Gradebook"),
        link("/people", "Students & courses"),
      );
    }
  }
  const logout = m
    ? h(
        "button",
        {
          type: "button",
          class: "link",
          onclick: handler(async () => {
            await api("POST", "/api/logout").catch(() => undefined);
            setBearer(null);
            me = null;
            location.hash = "#/login";
          }),
        },
        "Log out",
      )
    : null;
  return h(
    "div",
    { class: "bar" },
    h("a", { class: "brand", href: "#/" }, "Cart-pendulum lab"),
    m ? h("nav", { "aria-label": "Main" }, h("ul", {}, ...items.map((i) => h("li", {}, i)))) : null,
    m ? h("span", { class: "who" }, `${m.name} (${m.role})`, " ", logout) : null,
  );
}

function markCurrent(path: string): void {
  document.querySelectorAll<HTMLAnchorElement>("header nav a").forEach((a) => {
    const target = a.getAttribute("href")!.slice(1);
    if (target === path || (target !== "/" && path.startsWith(target))) a.setAttribute("aria-current", "page");
    else a.removeAttribute("aria-current");
  });
}

let generation = 0;

async function render(): Promise<void> {
  for (const fn of leaving) fn();
  leaving = [];
  // Each render draws into its own element: a page still loading when the
  // address changes then draws into a detached element, never over the next.
  const gen = ++generation;
  const raw = location.hash.replace(/^#/, "") || "/";
  const [path, qs] = raw.split("?");
  const main = document.getElementById("main")!;
  const header = document.getElementById("top")!;

  if (me === null && path !== "/login") {
    try {
      me = await api<User>("GET", "/api/me");
    } catch (e) {
      if (!(e instanceof ApiError) || e.status === 401 || e.status === 0 || e.status === 404) {
        location.hash = `#/login?next=${encodeURIComponent(raw)}`;
        return;
      }
      throw e;
    }
  }
  if (gen !== generation) return;
  header.replaceChildren(nav(path === "/login" ? null : me));
  const root = h("div", { class: "page" });
  main.replaceChildren(root);

  if (path === "/login") {
    document.title = "Log in — Cart-pendulum lab";
    loginPage(root, new URLSearchParams(qs ?? ""), (m) => {
      me = m;
    });
    return;
  }
  for (const r of routes) {
    const m = r.pattern.exec(path);
    if (!m) continue;
    if (r.staff && !isStaff(me!)) break;
    const params: Record<string, string> = {};
    r.keys.forEach((k, i) => (params[k] = decodeURIComponent(m[i + 1])));
    document.title = `${r.title} — Cart-pendulum lab`;
    markCurrent(path);
    // A page that registers its clean-up after it was left is cleaned up at once.
    const onLeave = (fn: () => void) => (gen === generation ? leaving.push(fn) : fn());
    const ctx: Ctx = { me: me!, params, query: new URLSearchParams(qs ?? ""), onLeave };
    try {
      await r.page(root, ctx);
    } catch (e) {
      root.append(h("p", { class: "status error", role: "alert" }, e instanceof Error ? e.message : String(e)));
    }
    main.focus({ preventScroll: true });
    return;
  }
  root.append(h("h1", {}, "Page not found"), h("p", {}, h("a", { href: "#/" }, "Back to the dashboard")));
}

/**
 * A launch from an LMS lands with a one-time code in the address
 * (`#/new?assignment=3&lti_code=...`): exchange it for a session token, then
 * drop it from the address (and so from the history).
 */
async function ltiSignIn(): Promise<void> {
  const raw = location.hash.replace(/^#/, "");
  const [path, qs] = raw.split("?");
  const query = new URLSearchParams(qs ?? "");
  const code = query.get("lti_code");
  if (!code) return;
  query.delete("lti_code");
  const rest = query.toString();
  history.replaceState(null, "", `#${path || "/"}${rest ? `?${rest}` : ""}`);
  try {
    const s = await api<{ token: string; user: User }>("POST", "/api/lti/session", { code });
    setBearer(s.token);
    me = s.user;
  } catch {
    // A used or expired code: the page asks to log in, as without one.
  }
}

window.addEventListener("hashchange", () => void render());
void ltiSignIn().then(() => render());
