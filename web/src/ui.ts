// Small DOM helpers: the pages build their markup with `h` so that every
// control gets its label and attributes in one place (keyboard and screen
// reader users rely on them).

type Child = Node | string | number | null | undefined | false;
type Attrs = Record<string, string | number | boolean | EventListener | null | undefined>;

export function h<K extends keyof HTMLElementTagNameMap>(
  tag: K,
  attrs: Attrs = {},
  ...children: (Child | Child[])[]
): HTMLElementTagNameMap[K] {
  const el = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v === null || v === undefined || v === false) continue;
    if (k.startsWith("on") && typeof v === "function") {
      el.addEventListener(k.slice(2).toLowerCase(), v);
    } else if (k === "class") {
      el.className = String(v);
    } else if (k === "value" && "value" in el) {
      (el as HTMLInputElement).value = String(v);
    } else if (v === true) {
      el.setAttribute(k, "");
    } else {
      el.setAttribute(k, String(v));
    }
  }
  for (const c of children.flat()) {
    if (c === null || c === undefined || c === false) continue;
    el.append(c instanceof Node ? c : String(c));
  }
  return el;
}

/**
 * An async event listener for `addEventListener`: the listener reports its own
 * failures on the page; one it did not catch goes to the console instead of
 * becoming an unhandled rejection.
 */
export function handler<E extends Event>(listener: (e: E) => Promise<void>): (e: E) => void {
  return (e) => {
    listener(e).catch((err: unknown) => console.error(err));
  };
}

let fieldSeq = 0;

/** A labelled input: the label is tied to the control by id. */
export function field(
  label: string,
  input: HTMLInputElement | HTMLSelectElement | HTMLTextAreaElement,
  hint?: string,
): HTMLElement {
  if (!input.id) input.id = `f${++fieldSeq}`;
  const parts: Child[] = [h("label", { for: input.id }, label), input];
  if (hint) {
    const hid = `${input.id}-hint`;
    input.setAttribute("aria-describedby", hid);
    parts.push(h("small", { id: hid, class: "hint" }, hint));
  }
  return h("div", { class: "field" }, ...parts);
}

export function numberInput(name: string, value: number | string, step = "any"): HTMLInputElement {
  return h("input", { type: "number", name, step, value: String(value), inputmode: "decimal" });
}

export function select(name: string, options: [string, string][], value?: string): HTMLSelectElement {
  const s = h("select", { name }, ...options.map(([v, l]) => h("option", { value: v }, l)));
  if (value !== undefined) s.value = value;
  return s;
}

/** A region that announces its text to screen readers when it changes. */
export function statusBox(cls = "status"): HTMLElement {
  return h("div", { class: cls, role: "status", "aria-live": "polite" });
}

export function showError(box: HTMLElement, e: unknown): void {
  box.className = "status error";
  box.textContent = e instanceof Error ? e.message : String(e);
}

export function showOk(box: HTMLElement, text: string): void {
  box.className = "status ok";
  box.textContent = text;
}

export function fmt(v: number | null | undefined, digits = 3): string {
  if (v === null || v === undefined || !Number.isFinite(v)) return "—";
  if (Number.isInteger(v) && Math.abs(v) < 1e9) return String(v);
  const a = Math.abs(v);
  if (a !== 0 && (a >= 1e5 || a < 1e-3)) return v.toExponential(digits - 1);
  return v.toFixed(digits);
}

export function fmtComplex(re: number, im: number): string {
  if (Math.abs(im) < 1e-9) return fmt(re, 3);
  return `${fmt(re, 3)} ${im < 0 ? "−" : "+"} ${fmt(Math.abs(im), 3)}i`;
}

export function fmtTime(iso: string | null | undefined): string {
  if (!iso) return "—";
  const d = new Date(iso);
  if (Number.isNaN(d.getTime())) return iso;
  return d.toLocaleString(undefined, { dateStyle: "medium", timeStyle: "short" });
}

/** datetime-local input value (local time) from an ISO string, and back. */
export function toLocalInput(iso: string): string {
  const d = new Date(iso);
  const p = (n: number) => String(n).padStart(2, "0");
  return `${d.getFullYear()}-${p(d.getMonth() + 1)}-${p(d.getDate())}T${p(d.getHours())}:${p(d.getMinutes())}`;
}

export function fromLocalInput(v: string): string {
  return new Date(v).toISOString();
}

export function table(headers: string[], rows: Child[][], caption?: string): HTMLElement {
  return h(
    "div",
    { class: "table-wrap" },
    h(
      "table",
      {},
      caption ? h("caption", {}, caption) : null,
      h("thead", {}, h("tr", {}, ...headers.map((t) => h("th", { scope: "col" }, t)))),
      h("tbody", {}, ...rows.map((r) => h("tr", {}, ...r.map((c) => h("td", {}, c))))),
    ),
  );
}

export function badge(text: string): HTMLElement {
  return h("span", { class: `badge badge-${text.replace(/[^a-z_]/gi, "")}` }, text);
}

/** A value for a definition list: numbers formatted, small objects as "k v, k v". */
export function fmtValue(v: unknown): string {
  if (typeof v === "number") return fmt(v, 4);
  if (v && typeof v === "object" && !Array.isArray(v))
    return Object.entries(v as Record<string, unknown>)
      .map(([k, x]) => `${k.replace(/_/g, " ")} ${typeof x === "number" ? fmt(x, 4) : String(x)}`)
      .join(", ");
  if (Array.isArray(v)) return v.map((x) => (typeof x === "number" ? fmt(x, 4) : String(x))).join(", ");
  return String(v);
}
