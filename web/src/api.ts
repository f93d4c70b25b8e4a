// The lab's HTTP API (see docs/api.md). Every call goes to the same origin
// that served the page: the browser sends the session cookie, nothing
// leaves for a third-party host. The shapes come from the server's OpenAPI
// document (./api/openapi.json, types generated into ./api/schema.d.ts by
// `npm run api:types`).

import type { components } from "./api/schema";

type Schemas = components["schemas"];

/** The one error body the server answers with (docs/api.md, "Errors"). */
export interface ErrorBody {
  /** Stable machine code: `validation_failed`, `not_found`, `refused_by_precheck`... */
  error: string;
  /** The request field to blame (dotted path), when one is. */
  field?: string;
  reason: string;
  /** With `refused_by_precheck`: the run simulated on the rig's model. */
  simulation?: Simulation;
}

export class ApiError extends Error {
  constructor(
    public status: number,
    message: string,
    /** The server's error body; absent when the answer was not one (no connection, a proxy's page). */
    public body?: ErrorBody,
    /** `Retry-After` (s) of a 503 or 429: when the server asks to be tried again. */
    public retryAfterS?: number,
  ) {
    super(message);
  }

  get field(): string | undefined {
    return this.body?.field;
  }
}

function isErrorBody(v: unknown): v is ErrorBody {
  if (!v || typeof v !== "object") return false;
  const b = v as Record<string, unknown>;
  return typeof b.error === "string" && typeof b.reason === "string" && (b.field === undefined || typeof b.field === "string");
}

/** "field: reason" from the server's error body, or words for the bare status. */
export function errorMessage(status: number, body: unknown): { message: string; body?: ErrorBody } {
  if (isErrorBody(body)) {
    const { field, reason } = body;
    return { message: field && !reason.includes(field) ? `${field}: ${reason}` : reason, body };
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

function parseBody(text: string): unknown {
  if (!text) return undefined;
  try {
    return JSON.parse(text);
  } catch {
    return text;
  }
}

// A launch from an LMS (docs/lti.md) signs in with a bearer token rather than the
// session cookie: inside the LMS's iframe the lab's cookie is a third-party one,
// which browsers no longer send. The page keeps the token in memory, and for the
// tab in sessionStorage where the browser allows it (Chromium denies storage to a
// third-party frame); a bearer token is never sent by the browser on its own, so
// it needs no CSRF defence.
const BEARER_KEY = "cartpole_lti_bearer";

function storedBearer(): string | null {
  try {
    return sessionStorage.getItem(BEARER_KEY);
  } catch {
    return null;
  }
}

let bearer: string | null = storedBearer();

/** Use (or with `null`, forget) the bearer token of an LMS launch. */
export function setBearer(token: string | null): void {
  bearer = token;
  try {
    if (token) sessionStorage.setItem(BEARER_KEY, token);
    else sessionStorage.removeItem(BEARER_KEY);
  } catch {
    // Storage refused (a sandboxed frame): the token lives in memory only.
  }
}

function authHeaders(): Record<string, string> {
  return bearer ? { Authorization: `Bearer ${bearer}` } : {};
}

export async function api<T = unknown>(method: string, path: string, body?: unknown, opts: CallOptions = {}): Promise<T> {
  const headers: Record<string, string> = { Accept: "application/json", ...authHeaders(), ...opts.headers };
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
  const parsed = parseBody(await res.text());
  if (!res.ok) {
    const { message, body: err } = errorMessage(res.status, parsed);
    const retry = Number(res.headers.get("Retry-After"));
    throw new ApiError(res.status, message, err, Number.isFinite(retry) && retry > 0 ? retry : undefined);
  }
  return parsed as T;
}

/**
 * Call again while the server answers 503 with `Retry-After` (it is busy, e.g. with
 * a class's password checks), waiting that long times a random 1-2 (so that the
 * retries do not arrive together), at most `tries` times in all; `waiting` hears
 * each wait (s). Any other failure is thrown at once.
 */
export async function retryWhenBusy<T>(
  call: () => Promise<T>,
  waiting: (seconds: number) => void = () => {},
  tries = 8,
  sleep: (ms: number) => Promise<void> = (ms) => new Promise((r) => setTimeout(r, ms)),
): Promise<T> {
  for (let attempt = 1; ; attempt++) {
    try {
      return await call();
    } catch (err) {
      if (!(err instanceof ApiError) || err.status !== 503 || err.retryAfterS === undefined || attempt >= tries) throw err;
      const s = err.retryAfterS * (1 + Math.random());
      waiting(Math.ceil(s));
      await sleep(s * 1000);
    }
  }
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
    res = await fetch(url, { credentials: "same-origin", headers: { Accept: "application/json", ...authHeaders() } });
  } catch {
    throw new ApiError(0, "The lab server cannot be reached. Check your connection and try again.");
  }
  const parsed = parseBody(await res.text());
  if (!res.ok) {
    const { message, body: err } = errorMessage(res.status, parsed);
    throw new ApiError(res.status, message, err);
  }
  const next = res.headers.get("X-Next-After");
  return { items: Array.isArray(parsed) ? (parsed as T[]) : [], next: next ? Number(next) : null };
}

/** Every page of a list that stays short (courses, accounts), up to `maxPages`. */
export async function allPages<T>(path: string, maxPages = 50): Promise<T[]> {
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

export async function apiText(path: string): Promise<string> {
  const res = await fetch(path, { credentials: "same-origin", headers: authHeaders() });
  if (!res.ok) {
    const { message, body } = errorMessage(res.status, parseBody(await res.text()));
    throw new ApiError(res.status, message, body);
  }
  return res.text();
}

// ---- shapes -----------------------------------------------------------------

// From the document.
export type Role = Schemas["Role"];
export type User = Schemas["User"];
export type UserRef = Schemas["UserRef"];
export type Course = Schemas["Course"];
/** A course in `GET /api/courses`: its members counted, not embedded. */
export type CourseItem = Omit<Course, "members"> & { member_count: number };
export type Slot = Schemas["Slot"];
/** `GET /api/rigs`; the document leaves `current_slot` untyped: it is a `Slot`. */
export type Rig = Omit<Schemas["RigView"], "current_slot"> & { current_slot: Slot | null };
export type RosterResult = Schemas["RosterResult"];
export type NewSlot = Schemas["NewSlot"];

// Answers the document does not type yet (their handlers build JSON by hand),
// written as docs/api.md and docs/grading.md state them.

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

/** The body of `POST /api/jobs`. */
export interface JobSpec {
  target: string;
  configuration: Configuration;
  controller: Controller;
  reference: Reference;
  duration_s: number;
}

export type JobStatus = "queued" | "running" | "done" | "failed" | "cancelled" | "interrupted";

export interface Eigen {
  re: number;
  im: number;
}

export interface Stop {
  t: number;
  reason: string;
}

export type Metrics = Record<string, number | boolean | string | null>;

/** `GET /api/jobs/{id}`. */
export interface Job {
  id: number;
  owner: UserRef;
  target: string;
  configuration: Configuration;
  controller: Controller;
  gains: number[];
  closed_loop_poles: Eigen[] | null;
  reference: Reference;
  duration_s: number;
  status: JobStatus;
  /** Place in the queue (0 = next) while queued. */
  position: number | null;
  estimated_start: string | null;
  created_at: string;
  started_at: string | null;
  finished_at: string | null;
  stopped: Stop | null;
  metrics: Metrics | null;
  telemetry: Record<string, unknown> | null;
  error: string | null;
  links: { self: string; live: string; csv: string; json: string };
}

/** The precheck's simulated run (in a `refused_by_precheck` error). */
export interface Simulation {
  stopped: Stop | null;
  metrics: Metrics;
  frames: Record<string, number[]>;
}

export function finished(j: Job): boolean {
  return j.status !== "queued" && j.status !== "running";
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
    if (finished(j)) return j;
    if (Date.now() - t0 > timeoutMs) throw new Error(`job ${id} is still ${j.status}`);
    await new Promise((r) => setTimeout(r, delay));
    delay = Math.min(1000, delay * 1.5);
  }
}
