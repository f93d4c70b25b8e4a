// The lab's HTTP API (see docs/api.md). Every call goes to the same origin
// that served the page: the browser sends the session cookie, nothing
// leaves for a third-party host.

export class ApiError extends Error {
  constructor(
    public status: number,
    message: string,
    public field?: string,
    public body?: unknown,
  ) {
    super(message);
  }
}

type Json = Record<string, unknown>;

function errorMessage(status: number, body: unknown): { message: string; field?: string } {
  if (body && typeof body === "object") {
    const b = body as Json;
    const inner = (typeof b.error === "object" && b.error ? (b.error as Json) : b) as Json;
    const field = typeof inner.field === "string" ? inner.field : undefined;
    const reason =
      (typeof inner.message === "string" && inner.message) ||
      (typeof inner.reason === "string" && inner.reason) ||
      (typeof b.error === "string" && b.error) ||
      (typeof inner.detail === "string" && inner.detail) ||
      "";
    if (reason) return { message: field && !reason.includes(field) ? `${field}: ${reason}` : reason, field };
  }
  if (status === 401) return { message: "You are not logged in (or your session expired)." };
  if (status === 403) return { message: "You are not allowed to do that." };
  if (status === 404) return { message: "Not found." };
  return { message: `The server answered ${status}.` };
}

export interface CallOptions {
  headers?: Record<string, string>;
  /** Send this text as the body instead of JSON (e.g. a CSV roster). */
  text?: string;
  contentType?: string;
}

export async function api<T = unknown>(method: string, path: string, body?: unknown, opts: CallOptions = {}): Promise<T> {
  const headers: Record<string, string> = { Accept: "application/json", ...opts.headers };
  const init: RequestInit = { method, credentials: "same-origin", headers };
  if (opts.text !== undefined) {
    init.body = opts.text;
    headers["Content-Type"] = opts.contentType ?? "text/plain";
  } else if (body !== undefined) {
    init.body = JSON.stringify(body);
    headers["Content-Type"] = "application/json";
  }
  let res: Response;
  try {
    res = await fetch(path, init);
  } catch {
    throw new ApiError(0, "The lab server cannot be reached. Check your connection and try again.");
  }
  const text = await res.text();
  let parsed: unknown = undefined;
  if (text) {
    try {
      parsed = JSON.parse(text);
    } catch {
      parsed = text;
    }
  }
  if (!res.ok) {
    const { message, field } = errorMessage(res.status, parsed);
    throw new ApiError(res.status, message, field, parsed);
  }
  return parsed as T;
}

export async function apiText(path: string): Promise<string> {
  const res = await fetch(path, { credentials: "same-origin" });
  if (!res.ok) {
    const text = await res.text();
    let parsed: unknown = text;
    try {
      parsed = JSON.parse(text);
    } catch {
      /* plain text error */
    }
    const { message } = errorMessage(res.status, parsed);
    throw new ApiError(res.status, message);
  }
  return res.text();
}

/** One page of a list (docs/api.md, "Pages"): its rows and the next page's cursor. */
export interface Page<T> {
  items: T[];
  /** Pass as `after` for the next page; `null` on the last page. */
  next: number | null;
}

/** A page of a list: the first, or the one after the cursor `after`. */
export async function apiPage<T>(path: string, after?: number | null): Promise<Page<T>> {
  const url = after == null ? path : `${path}${path.includes("?") ? "&" : "?"}after=${after}`;
  let res: Response;
  try {
    res = await fetch(url, { credentials: "same-origin", headers: { Accept: "application/json" } });
  } catch {
    throw new ApiError(0, "The lab server cannot be reached. Check your connection and try again.");
  }
  const text = await res.text();
  let parsed: unknown = text;
  try {
    parsed = JSON.parse(text);
  } catch {
    /* plain text error */
  }
  if (!res.ok) {
    const { message, field } = errorMessage(res.status, parsed);
    throw new ApiError(res.status, message, field, parsed);
  }
  const next = res.headers.get("X-Next-After");
  return { items: list<T>(parsed), next: next === null || next === "" ? null : Number(next) };
}

/** Every page of a short list (courses, a course's members), up to `maxPages`. */
export async function allPages<T>(path: string, maxPages = 20): Promise<T[]> {
  const out: T[] = [];
  let after: number | null = null;
  for (let i = 0; i < maxPages; i++) {
    const p: Page<T> = await apiPage<T>(path, after);
    out.push(...p.items);
    if (p.next === null) break;
    after = p.next;
  }
  return out;
}

/**
 * Whether the server has this feature at all: the route is unknown ("no such
 * API endpoint"), or the method is not served on it.
 */
export function isMissing(e: unknown): boolean {
  if (!(e instanceof ApiError)) return false;
  if (e.status === 405 || e.status === 501) return true;
  return e.status === 404 && /API endpoint/i.test(e.message);
}

// ---- shapes -----------------------------------------------------------------

export type Role = "student" | "instructor" | "admin";
export interface Me {
  id: number;
  name: string;
  role: Role;
}

export type Configuration = "gantry" | "inverted" | "swing_up" | "cart_only";

export type Controller =
  | { gains: number[] }
  | { poles: [number, number][] }
  | { lqr: { q: number[] | number[][]; r: number } };

export type Reference =
  | { kind: "zero" }
  | { kind: "step"; amplitude: number; at?: number }
  | { kind: "square"; amplitude: number; period: number }
  | { kind: "sine"; amplitude: number; period: number }
  | { kind: "samples"; dt: number; values: number[] };

export interface JobSpec {
  target: string;
  configuration: Configuration;
  controller: Controller;
  reference: Reference;
  duration_s: number;
  assignment_id?: number;
}

export interface Job {
  id: number;
  status: string;
  target?: string;
  rig?: string;
  configuration?: string;
  position?: number | null;
  queue_position?: number | null;
  estimated_start?: string | null;
  created_at?: string;
  submitted_at?: string;
  started_at?: string | null;
  finished_at?: string | null;
  owner?: { id: number; name: string } | string;
  closed_loop_poles?: Eigen[] | null;
  stopped?: { t: number; reason: string } | null;
  links?: Record<string, string>;
  spec?: JobSpec;
  request?: JobSpec;
  controller?: Controller;
  reference?: Reference;
  duration_s?: number;
  K?: number[];
  gains?: number[];
  metrics?: Record<string, number | boolean | string | null>;
  telemetry?: Record<string, number | null>;
  timing?: Record<string, number | null>;
  error?: string | null;
  assignment_id?: number | null;
  grade?: Grade | null;
}

export interface Eigen {
  re: number;
  im: number;
}

export interface Series {
  t: number[];
  x: number[];
  theta: number[];
  u: number[];
  r?: number[];
}

export interface Grade {
  score?: number | Grade;
  total?: number;
  max?: number;
  criteria?: { metric: string; value?: number | null; score?: number; weight?: number; points?: number; note?: string; [k: string]: unknown }[];
  metrics?: Record<string, number | boolean | string | null>;
  evidence?: unknown;
  [k: string]: unknown;
}

export function jobPosition(j: Job): number | null {
  const p = j.queue_position ?? j.position;
  return typeof p === "number" ? p : null;
}

export function jobGains(j: Job): number[] | undefined {
  return j.K ?? j.gains;
}

export function jobSpec(j: Job): Partial<JobSpec> {
  const s = j.spec ?? j.request;
  if (s) return s;
  return {
    target: j.target,
    configuration: j.configuration as Configuration | undefined,
    controller: j.controller,
    reference: j.reference,
    duration_s: j.duration_s,
  };
}

/** Pull a list out of `[...]` or `{items: [...]}` / `{jobs: [...]}` answers. */
export function list<T>(v: unknown, key?: string): T[] {
  if (Array.isArray(v)) return v as T[];
  if (v && typeof v === "object") {
    const o = v as Json;
    for (const k of [key, "items", "data", "results"].filter(Boolean) as string[]) {
      if (Array.isArray(o[k])) return o[k] as T[];
    }
    const arr = Object.values(o).find(Array.isArray);
    if (arr) return arr as T[];
  }
  return [];
}

export interface Simulation {
  stopped?: { t: number; reason: string } | null;
  metrics?: Record<string, number | boolean | string | null>;
  frames?: Record<string, number[]>;
}

export function ownerName(j: Job): string {
  if (!j.owner) return "—";
  return typeof j.owner === "string" ? j.owner : j.owner.name;
}

/** A fresh idempotency key (randomUUID is missing on plain-http LAN origins). */
export function idempotencyKey(): string {
  if (typeof crypto !== "undefined" && "randomUUID" in crypto) return crypto.randomUUID();
  return `k${Date.now().toString(36)}${Math.random().toString(36).slice(2)}`;
}

/** Wait for a job to leave queued/running (virtual jobs finish in a moment). */
export async function waitFinished(id: number, timeoutMs = 60000): Promise<Job> {
  const t0 = Date.now();
  let delay = 100;
  for (;;) {
    const j = await api<Job>("GET", `/api/jobs/${id}`);
    if (!["queued", "running"].includes(j.status)) return j;
    if (Date.now() - t0 > timeoutMs) throw new Error(`job ${id} is still ${j.status}`);
    await new Promise((r) => setTimeout(r, delay));
    delay = Math.min(1000, delay * 1.5);
  }
}
