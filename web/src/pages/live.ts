// The live view: the rig drawn to scale and strip charts, driven by the
// job's (or a rig's) WebSocket stream; the queue position while waiting and
// the loop's timing telemetry.

import { api, apiText, type Job, type JobStatus } from "../api";
import { parseCsv } from "../recording";
import { explainStop } from "../explain";
import type { Ctx } from "../main";
import { PALETTE, StripChart } from "../plots";
import { RigCanvas } from "../rig-canvas";
import { badge, fmt, fmtTime, h, showError, statusBox, fmtValue, handler } from "../ui";

interface Frame {
  type: "frame";
  t: number;
  x: number;
  theta: number;
  u: number;
  r?: number | null;
  wall_ms?: number;
}
type Msg =
  | Frame
  | { type: "status"; status: JobStatus; position?: number | null; estimated_start?: string | null; started_at?: string; job?: Job }
  | { type: "lagged"; missed: number }
  | { type: "rig"; status: string; job: number | null; queued: number };

const FINAL = ["done", "failed", "cancelled", "interrupted"];

export async function livePage(root: HTMLElement, ctx: Ctx): Promise<void> {
  const jobId = ctx.params.id ? Number(ctx.params.id) : null;
  const rigName = ctx.params.rig ?? null;
  const wsPath = jobId !== null ? `/api/jobs/${jobId}/live` : `/api/rigs/${encodeURIComponent(rigName ?? "")}/live`;

  const title = h("h1", {}, jobId !== null ? `Experiment #${jobId}: live` : `Rig ${rigName}: live`);
  const statusLine = h("p", { class: "live-status", role: "status", "aria-live": "polite" }, "Connecting…");
  const queueBox = h("div", { class: "queue", hidden: true, "aria-live": "polite" });
  // Frame the drawing for where the rod will be in this configuration.
  let reach: "up" | "down" | "both" = "both";
  if (jobId !== null) {
    const j = await api<Job>("GET", `/api/jobs/${jobId}`); // a job you may not see: "Not found"
    if (j.configuration === "inverted") reach = "up";
    else if (j.configuration === "gantry" || j.configuration === "cart_only") reach = "down";
  }
  const rig = new RigCanvas(reach);
  rig.set({ x: 0, theta: reach === "up" ? Math.PI : 0 });
  const readout = h("p", { class: "readout", "aria-live": "off" }, "t = —");
  const charts = [
    new StripChart("Cart x and reference r (m) against t (s)", [
      { label: "x", unit: "m", color: PALETTE.x },
      { label: "r", unit: "m", color: PALETTE.r, dash: [6, 4] },
    ]),
    new StripChart("Pendulum angle θ (rad) against t (s)", [{ label: "θ", unit: "rad", color: PALETTE.theta }]),
    new StripChart("Force command u (N) against t (s)", [{ label: "u", unit: "N", color: PALETTE.u }]),
  ];
  const telemetry = h("dl", { class: "metrics", id: "telemetry" });
  const actions = h("div", { class: "buttons" });
  const msgBox = statusBox();

  root.append(
    title,
    statusLine,
    queueBox,
    h("div", { class: "live-grid" }, h("div", { class: "rig-wrap" }, rig.canvas, readout), h("div", { class: "charts" }, ...charts.map((c) => c.el))),
    h("section", { "aria-labelledby": "tel-h" }, h("h2", { id: "tel-h" }, "Timing"), telemetry),
    actions,
    msgBox,
  );

  // Client-side stream statistics: delivered frame rate and latency.
  let frames = 0;
  let windowStart = performance.now();
  let rate = 0;
  let lastLatency: number | null = null;
  let missed = 0;
  let lastT = -1;
  let serverTel: Record<string, unknown> = {};
  const renderTelemetry = () => {
    const rows: [string, string][] = [
      ["frames received", `${fmt(rate, 1)} per second`],
      ["stream latency", lastLatency === null ? "—" : `${fmt(lastLatency, 1)} ms`],
      ["frames lost (slow connection)", String(missed)],
    ];
    for (const [k, v] of Object.entries(serverTel)) rows.push([k.replace(/_/g, " "), fmtValue(v)]);
    telemetry.replaceChildren(...rows.flatMap(([k, v]) => [h("dt", {}, k), h("dd", {}, v)]));
  };
  renderTelemetry();
  const telTimer = window.setInterval(() => {
    const now = performance.now();
    rate = (frames * 1000) / (now - windowStart);
    frames = 0;
    windowStart = now;
    renderTelemetry();
  }, 1000);

  const setStatus = (s: string, extra = "") => {
    statusLine.replaceChildren("Status: ", badge(s), extra ? ` ${extra}` : "");
    statusLine.dataset.status = s;
  };

  // A finished job sends no frames: show its recording in the charts (at the
  // stream's 100 Hz) and the rig in its final state.
  const showRecorded = async () => {
    if (jobId === null || frames > 0 || lastT >= 0) return;
    try {
      const c = parseCsv(await apiText(`/api/jobs/${jobId}/recording.csv`));
      const n = c.t.length;
      const step = Math.max(1, Math.round(0.01 / Math.max(1e-6, c.t[1] - c.t[0])));
      for (let i = 0; i < n; i += step) {
        const r = c.r ? c.r[i] : null;
        charts[0].push(c.t[i], [c.x[i], r]);
        charts[1].push(c.t[i], [c.theta[i]]);
        charts[2].push(c.t[i], [c.u[i]]);
      }
      const k = n - 1;
      rig.set({ x: c.x[k], theta: c.theta[k], r: c.r ? c.r[k] : null, u: c.u[k] });
      readout.textContent = `Finished: the last ${fmt(Math.min(10, c.t[k]), 0)} s of the recording. Final x = ${fmt(c.x[k] * 100, 1)} cm, θ = ${fmt(c.theta[k], 3)} rad.`;
    } catch {
      /* no recording (cancelled before it ran) */
    }
  };

  const finish = (job: Job | undefined) => {
    void showRecorded();
    if (job?.telemetry) serverTel = job.telemetry;
    renderTelemetry();
    queueBox.hidden = true;
    const stop = explainStop(job?.stopped);
    if (stop) msgBox.replaceChildren(h("p", { class: "status error" }, stop));
    if (job?.error) msgBox.append(h("p", { class: "status error" }, job.error));
    if (jobId !== null) actions.replaceChildren(h("a", { class: "button", href: `#/jobs/${jobId}`, id: "open-results" }, "Open the results"));
  };

  // Poll the job for the loop's telemetry and the queue estimate while live.
  let pollTimer = 0;
  const poll = async () => {
    if (jobId === null) return;
    try {
      const j = await api<Job>("GET", `/api/jobs/${jobId}`);
      if (j.telemetry) serverTel = j.telemetry;
      if (!FINAL.includes(j.status)) pollTimer = window.setTimeout(() => void poll(), 2000);
    } catch {
      /* the socket reports problems */
    }
  };
  if (jobId !== null) {
    const cancel = h("button", { type: "button", class: "secondary" }, "Cancel this experiment");
    cancel.addEventListener("click", handler(async () => {
      try {
        await api("POST", `/api/jobs/${jobId}/cancel`);
      } catch (e) {
        showError(msgBox, e);
      }
    }));
    actions.append(cancel);
    void poll();
  }

  let ws: WebSocket | null = null;
  let closed = false;
  let reconnectTimer = 0;
  const onFrame = (f: Frame) => {
    if (f.t < lastT - 0.5) charts.forEach((c) => c.clear()); // a new job on a rig stream
    lastT = f.t;
    frames++;
    if (typeof f.wall_ms === "number") lastLatency = Date.now() - f.wall_ms;
    rig.set({ x: f.x, theta: f.theta, r: f.r, u: f.u });
    charts[0].push(f.t, [f.x, f.r]);
    charts[1].push(f.t, [f.theta]);
    charts[2].push(f.t, [f.u]);
    readout.textContent = `t = ${fmt(f.t, 2)} s   x = ${fmt(f.x * 100, 1)} cm   θ = ${fmt(f.theta, 3)} rad   u = ${fmt(f.u, 2)} N`;
  };
  const onMsg = (m: Msg) => {
    switch (m.type) {
      case "frame":
        onFrame(m);
        break;
      case "lagged":
        missed += m.missed;
        break;
      case "rig":
        setStatus(m.status, m.job ? `running job #${m.job}, ${m.queued} waiting` : `${m.queued} waiting`);
        break;
      case "status": {
        const extra = m.status === "running" && m.started_at ? `since ${fmtTime(m.started_at)}` : "";
        setStatus(m.status, extra);
        const pos = m.status === "queued" ? (m.position ?? null) : null;
        if (m.status === "queued") {
          queueBox.hidden = false;
          queueBox.replaceChildren(
            h("strong", { id: "queue-position" }, pos === null || pos === undefined ? "Waiting in the queue" : pos === 0 ? "Next in the queue" : `Position ${pos + 1} in the queue`),
            m.estimated_start ? ` — expected to start around ${fmtTime(m.estimated_start)}` : "",
          );
        } else queueBox.hidden = true;
        if (FINAL.includes(m.status) && jobId !== null) {
          closed = true;
          finish(m.job);
        }
        break;
      }
    }
  };
  const connect = () => {
    const proto = location.protocol === "https:" ? "wss" : "ws";
    const since = lastT >= 0 ? `?since=${lastT.toFixed(3)}` : "";
    ws = new WebSocket(`${proto}://${location.host}${wsPath}${since}`);
    ws.onmessage = (ev) => {
      try {
        onMsg(JSON.parse(String(ev.data)) as Msg);
      } catch {
        /* ignore a malformed message rather than stop the view */
      }
    };
    ws.onclose = () => {
      if (closed) return;
      statusLine.append(" (connection lost, reconnecting…)");
      reconnectTimer = window.setTimeout(connect, 1000);
    };
  };
  connect();
  ctx.onLeave(() => {
    closed = true;
    ws?.close();
    clearInterval(telTimer);
    clearTimeout(pollTimer);
    clearTimeout(reconnectTimer);
  });
}
