// The mismatch diagnosis of a stored job (POST /api/jobs/{id}/diagnose): the
// rig's run replayed on its declared model (its virtual run), where the two
// differ, the physics the model left out (fitted), and the fit improving on
// the held-out part of the run. Shown on the results page.

import type uPlot from "uplot";
import { api, ApiError } from "../api";
import { PlotGroup, interactivePlot, type SeriesDef } from "../plots";
import { field, fmt, h, numberInput, showError, statusBox, table } from "../ui";

// ---- the answer's shape (server/src/diagnosis/api.rs, report.rs) -------------

type Verdict = "explained" | "no_significant_mismatch" | "unexplained";

interface Window {
  t_start: number;
  t_end: number;
  signal: string;
  score: number;
  note: string;
}

interface Alternative {
  effect: string;
  parameters: Record<string, number>;
  improvement: number;
}

interface Finding {
  effect: string;
  parameters: Record<string, number>;
  evidence: string;
  improvement: number;
  alternatives?: Alternative[];
  separating_experiment?: string;
}

/** The nominal residual of one signal tested as system identification does (MATLAB's `resid`). */
interface ResidualTest {
  signal: string;
  grid_s: number;
  band: number;
  autocorrelation_peak: number;
  autocorrelation_lag_s: number;
  white: boolean;
  input_correlation_peak: number;
  input_correlation_lag_s: number;
  input_correlated: boolean;
  /** From lag -max to +max grid steps. */
  input_correlation: number[];
}

/** One horizon of the prediction ladder. */
interface HorizonFloor {
  horizon_s: number;
  floor: Record<string, number>;
  nominal: Record<string, number>;
  drive: string;
}

/** What an unexplained mismatch leaves. */
interface Remaining {
  floors: number;
  nominal_floors: number;
  removed: number;
  windows: Window[];
}

/** The best effect, when the declared parameters' tolerances can make it. */
interface Tolerated {
  effect: string;
  parameters: Record<string, number>;
  floors: number;
  nominal_floors: number;
}

interface Report {
  verdict: Verdict;
  mismatch: Window[];
  diagnosis: Finding[];
  fit: { before: Record<string, number>; after: Record<string, number>; held_out: boolean; horizon_s?: number };
  residual_analysis?: ResidualTest[];
  horizons?: HorizonFloor[];
  remaining?: Remaining;
  within_tolerances?: Tolerated;
}

interface SignalPlot {
  recording: (number | null)[];
  nominal: (number | null)[];
  corrected: (number | null)[];
}

export interface Diagnosis {
  job: number;
  report: Report;
  summary: string;
  method: string;
  noise_floor: Record<string, number>;
  plot: { t: number[]; signals: Record<string, SignalPlot>; held_out_from_s: number };
}

// ---- words and units ----------------------------------------------------------

const VERDICT: Record<Verdict, { title: string; text: string }> = {
  explained: {
    title: "Explained",
    text: "The run departs from the declared model, and the effects below account for it: with them the model reproduces the part of the run it was not fitted on.",
  },
  no_significant_mismatch: {
    title: "No significant mismatch",
    text: "The declared model reproduces this run to within the recording's own noise and quantisation.",
  },
  unexplained: {
    title: "Unexplained",
    text: "The run departs from the declared model beyond its noise, and no effect of the vocabulary accounts for it.",
  },
};

/** What each effect of the vocabulary (recording-format.md) means. */
const MEANING: Record<string, string> = {
  actuator_delay: "transport delay between command and force",
  actuator_lag: "first-order lag of the force (current loop, amplifier)",
  force_gain_error: "applied force = gain × commanded",
  actuator_deadzone: "no force below a threshold",
  force_offset: "a constant force added to the command",
  track_tilt: "the track rises toward +x",
  cable_compliance: "elastic cable between motor and cart",
  angle_sensor_offset: "measured angle = true angle + offset",
  cart_coulomb_friction: "cart friction missing from the model",
  cart_mass_error: "the effective cart mass differs",
  pendulum_tip_mass: "a point mass at the rod's tip",
  position_dependent_friction: "a rough spot on the track",
  pendulum_air_drag: "aerodynamic drag on the rod",
};

/** The unit of a parameter, from its name's suffix (recording-format.md's convention). */
function unitOf(name: string): string {
  const suffixes: [string, string][] = [
    ["_ns_per_m", "N·s/m"],
    ["_n_per_m", "N/m"],
    ["_s_per_m", "s/m"],
    ["_rad", "rad"],
    ["_kg", "kg"],
    ["_n", "N"],
    ["_m", "m"],
    ["_s", "s"],
  ];
  for (const [suf, unit] of suffixes) if (name.endsWith(suf)) return unit;
  if (name === "coefficient") return "N·m·s²/rad²";
  return ""; // a ratio (gain)
}

function fmtParams(p: Record<string, number>): string {
  return Object.entries(p)
    .map(([k, v]) => `${k} = ${fmt(v, 4)}${unitOf(k) ? ` ${unitOf(k)}` : ""}`)
    .join(", ");
}

const pct = (v: number) => `${fmt(100 * v, 0)} %`;

/** Display scale of a signal: the report's m and rad shown as mm and mrad. */
function scaleOf(signal: string): { k: number; unit: string; label: string } {
  if (signal === "x") return { k: 1e3, unit: "mm", label: "Cart position x" };
  if (signal === "theta") return { k: 1e3, unit: "mrad", label: "Pendulum angle θ" };
  return { k: 1, unit: "", label: signal };
}

/** Entries with x first, then θ, then any other signal. */
function bySignal<T>(m: Record<string, T>): [string, T][] {
  return Object.entries(m).sort(([a], [b]) => signalOrder(a, b));
}

/** x first, then θ, then any other signal by name. */
function signalOrder(a: string, b: string): number {
  const rank = (k: string) => (k === "x" ? 0 : k === "theta" ? 1 : 2);
  return rank(a) - rank(b) || a.localeCompare(b);
}

/** A signal's symbol on the page. */
const symbolOf = (s: string) => (s === "theta" ? "θ" : s);

// ---- the parts of the answer --------------------------------------------------

function verdictView(d: Diagnosis): HTMLElement {
  const v = VERDICT[d.report.verdict] ?? { title: d.report.verdict, text: "" };
  return h(
    "div",
    { id: "diagnosis-verdict", class: `verdict verdict-${d.report.verdict}`, "data-verdict": d.report.verdict },
    h("p", { class: "verdict-title" }, h("strong", {}, `Verdict: ${v.title}.`), " ", v.text),
    h("p", { class: "hint" }, d.method),
  );
}

function findingsView(d: Diagnosis): HTMLElement {
  const f = d.report.diagnosis;
  if (f.length === 0)
    return h(
      "p",
      { id: "diagnosis-findings" },
      d.report.within_tolerances
        ? "No effect beyond what the declared parameters' tolerances can make (below)."
        : "No effect of the vocabulary improves the held-out fit.",
    );
  const rows = f.map((x, i) => [
    String(i + 1),
    h("span", {}, h("strong", { class: "effect" }, x.effect), h("br"), h("small", { class: "hint" }, MEANING[x.effect] ?? "")),
    fmtParams(x.parameters),
    `−${pct(x.improvement)}`,
    x.evidence,
    x.alternatives?.length || x.separating_experiment
      ? h(
          "div",
          {},
          x.alternatives?.length
            ? h("ul", { class: "plain" }, ...x.alternatives.map((a) => h("li", {}, h("strong", {}, a.effect), ` (${fmtParams(a.parameters)}): held-out error −${pct(a.improvement)}`)))
            : null,
          x.separating_experiment ? h("p", { class: "hint" }, "To tell them apart: ", x.separating_experiment) : null,
        )
      : "none on this run",
  ]);
  const t = table(
    ["#", "Effect the model left out", "Fitted parameters", "Held-out error", "Evidence", "Look-alikes (as good here)"],
    rows,
    "The findings, ranked: each effect is added to the model in turn and its parameters fitted on the first part of the run",
  );
  t.id = "diagnosis-findings";
  // Each cell names its column, for the stacked layout of narrow screens (style.css).
  const heads = Array.from(t.querySelectorAll("th"), (th) => th.textContent ?? "");
  t.querySelectorAll("tbody tr").forEach((tr) => Array.from(tr.children).forEach((td, i) => ((td as HTMLElement).dataset.label = heads[i])));
  return t;
}

function fitView(d: Diagnosis): HTMLElement {
  const { before, after, held_out } = d.report.fit;
  const rows = bySignal(before).map(([s]) => {
    const { k, unit } = scaleOf(s);
    const b = before[s];
    const a = after[s];
    const floor = d.noise_floor[s];
    const v = (x: number | undefined) => (x === undefined ? "—" : `${fmt(x * k, 3)} ${unit}`);
    return [
      symbolOf(s),
      v(b),
      v(a),
      b > 0 && a !== undefined ? `${a <= b ? "−" : "+"}${fmt((100 * Math.abs(b - a)) / b, 0)} %` : "—",
      v(floor),
    ];
  });
  const heldFrom = d.plot.held_out_from_s;
  const t = table(
    ["Signal", "Nominal model", "Corrected model", "Change", "Noise floor"],
    rows,
    held_out
      ? `RMS error against the recording on the held-out part (from ${fmt(heldFrom, 2)} s, not used for the fit)${d.report.fit.horizon_s ? `, predicting ${fmt(d.report.fit.horizon_s, 3)} s ahead from the recording's states` : ""}`
      : "RMS error against the recording (the run was too short to hold a part out)",
  );
  t.id = "diagnosis-fit";
  return t;
}

const floors = (v: number) => `${fmt(v, 1)} noise floor${v === 1 ? "" : "s"}`;

/** Where the mismatch is: a table of windows (from, to, signal, score, regime). */
function windowTable(w: Window[], caption?: string): HTMLElement {
  return table(
    ["From (s)", "To (s)", "Signal", "Score (× noise floor)", "Where"],
    w.map((x) => [fmt(x.t_start, 3), fmt(x.t_end, 3), symbolOf(x.signal), fmt(x.score, 1), x.note]),
    caption,
  );
}

/** An unexplained mismatch: how much the best correction leaves, and where. */
function remainingView(r: Remaining): HTMLElement {
  return h(
    "div",
    { id: "diagnosis-remaining" },
    h(
      "p",
      {},
      h("strong", {}, "Left unexplained: "),
      `${floors(r.floors)} on the held-out part, against ${floors(r.nominal_floors)} for the declared model; the best correction removed ${pct(r.removed)} of the error.`,
    ),
    r.windows.length ? windowTable(r.windows, "Where the corrected model still misses") : h("p", { class: "hint" }, "No single window stands out: the miss is spread over the run."),
  );
}

/** No mismatch, because the best effect is no larger than the tolerances make it. */
function toleratedView(t: Tolerated): HTMLElement {
  return h(
    "p",
    { id: "diagnosis-tolerated" },
    h("strong", {}, "Within the declared parameters' tolerances: "),
    h("span", { class: "effect" }, t.effect),
    ` (${fmtParams(t.parameters)}) takes the held-out error from ${floors(t.nominal_floors)} to ${floors(t.floors)}. That is no more than the declared masses and friction, each anywhere within its tolerance, can do, so it is not a mismatch.`,
  );
}

const ms = (s: number) => `${fmt(1e3 * s, 1)} ms`;

/**
 * The declared model's residuals tested for whiteness and for correlation with
 * the commanded force over lags: a table per signal, and the cross-correlation
 * plotted against lag with the 99 % band of a white residual. A peak at a
 * positive lag (the residual follows the input) is the signature of a delay.
 */
function residualView(tests: ResidualTest[]): HTMLElement {
  const rows = tests.map((r) => [
    symbolOf(r.signal),
    `${r.white ? "white" : "not white"}: peak ${fmt(r.autocorrelation_peak, 2)} at ${ms(r.autocorrelation_lag_s)}`,
    `${r.input_correlated ? "correlated" : "within the band"}: peak ${fmt(r.input_correlation_peak, 2)} at ${ms(r.input_correlation_lag_s)}`,
    `± ${fmt(r.band, 3)}`,
  ]);
  const t = table(
    ["Signal", "Autocorrelation of the residual", "Correlation with the commanded force", "99 % band"],
    rows,
    "The nominal model's residuals, tested as system identification does: a white residual has nothing left to model; one correlated with the input at a lag points to a delay or a missing force",
  );
  t.id = "diagnosis-residuals";
  const charts = tests
    .filter((r) => r.input_correlation.length > 1)
    .map((r) => {
      const max = (r.input_correlation.length - 1) / 2;
      const lags = r.input_correlation.map((_, i) => 1e3 * (i - max) * r.grid_s);
      const sym = symbolOf(r.signal);
      const band = r.input_correlation.map(() => r.band);
      const defs: SeriesDef[] = [
        { label: `${sym} residual × force`, unit: "", color: "#7c3aed" },
        { label: "white band +", unit: "", color: "#64748b", dash: [4, 3], width: 1 },
        { label: "white band −", unit: "", color: "#64748b", dash: [4, 3], width: 1 },
      ];
      const el = interactivePlot(
        `Cross-correlation of the ${sym} residual with the commanded force, by lag (positive: the residual follows the force)`,
        defs,
        [lags, r.input_correlation, band, band.map((b) => -b)],
        180,
        undefined,
        { xLabel: "lag (ms)" },
      ).el;
      el.classList.add("residual-chart");
      el.dataset.signal = r.signal;
      return el;
    });
  return h("div", { id: "diagnosis-residual-analysis" }, t, h("div", { class: "plots" }, ...charts));
}

/** The ladder of prediction horizons: each one's noise floor and the declared model's miss. */
function horizonsView(hs: HorizonFloor[]): HTMLElement {
  const signals = [...new Set(hs.flatMap((x) => Object.keys(x.floor)))].sort(signalOrder);
  const v = (m: Record<string, number>, s: string) => {
    const { k, unit } = scaleOf(s);
    return m[s] === undefined ? "—" : `${fmt(m[s] * k, 3)} ${unit}`;
  };
  const rows = hs.map((x) => [
    `${fmt(x.horizon_s, 3)} s`,
    x.drive === "recorded_command" ? "recorded command" : "declared controller",
    ...signals.flatMap((s) => [v(x.floor, s), v(x.nominal, s)]),
  ]);
  const heads = signals.flatMap((s) => {
    const sym = symbolOf(s);
    return [`${sym} noise floor`, `${sym} declared model`];
  });
  const t = table(
    ["Horizon", "Driven by", ...heads],
    rows,
    "Predictions from the recording's states over each horizon: the noise floor (measurement, start states within their error, parameters within their tolerances, integrator) and the declared model's held-out RMS error",
  );
  t.id = "diagnosis-horizons";
  return h("details", {}, h("summary", {}, `The ${hs.length} prediction horizons compared`), t);
}

function windowsView(d: Diagnosis): HTMLElement {
  const w = d.report.mismatch;
  if (w.length === 0) return h("p", {}, "No window of the nominal replay exceeds the noise floor.");
  return h(
    "details",
    {},
    h("summary", {}, `The ${w.length} mismatch window${w.length === 1 ? "" : "s"} of the nominal model`),
    windowTable(w),
  );
}

/**
 * Shading drawn under the series: the mismatch windows of the signal (orange)
 * and the held-out part of the run (grey, with a dashed line where it starts).
 */
function shadingPlugin(windows: Window[], heldFrom: number, fig: () => HTMLElement): uPlot.Plugin {
  return {
    hooks: {
      drawClear: (u: uPlot) => {
        const ctx = u.ctx;
        const { top, height, left, width } = u.bbox;
        const px = (t: number) => Math.min(left + width, Math.max(left, u.valToPos(t, "x", true)));
        ctx.save();
        let shaded = 0;
        ctx.fillStyle = "rgba(245, 158, 11, 0.22)";
        for (const w of windows) {
          const a = px(w.t_start);
          const b = px(w.t_end);
          if (b - a > 0) {
            ctx.fillRect(a, top, Math.max(1, b - a), height);
            shaded++;
          }
        }
        const h0 = px(heldFrom);
        if (h0 < left + width) {
          ctx.fillStyle = "rgba(100, 116, 139, 0.10)";
          ctx.fillRect(h0, top, left + width - h0, height);
          ctx.strokeStyle = "#475569";
          ctx.lineWidth = Math.max(1, devicePixelRatio);
          ctx.setLineDash([6 * devicePixelRatio, 4 * devicePixelRatio]);
          ctx.beginPath();
          ctx.moveTo(h0, top);
          ctx.lineTo(h0, top + height);
          ctx.stroke();
          ctx.setLineDash([]);
          ctx.fillStyle = "#334155";
          ctx.font = `${12 * devicePixelRatio}px system-ui, sans-serif`;
          ctx.fillText("held out →", h0 + 4 * devicePixelRatio, top + 14 * devicePixelRatio);
        }
        ctx.restore();
        fig().dataset.shaded = String(shaded);
      },
    },
  };
}

/** A y range around the recording (a diverging replay must not squash it): at most its span again on each side. */
function rangeAround(rec: (number | null)[]): uPlot.Range.Function {
  const vals = rec.filter((v): v is number => typeof v === "number" && Number.isFinite(v));
  const rlo = Math.min(...vals);
  const rhi = Math.max(...vals);
  return (_u, min, max) => {
    const span = Math.max(rhi - rlo, 1e-6);
    const lo = Math.max(min ?? rlo, rlo - span);
    const hi = Math.min(max ?? rhi, rhi + span);
    const pad = (hi - lo) * 0.05 || 1e-3;
    return [lo - pad, hi + pad];
  };
}

function chartsView(d: Diagnosis): HTMLElement {
  const wrap = h("div", { class: "plots", id: "diagnosis-charts" });
  const group = new PlotGroup();
  for (const [s, p] of bySignal(d.plot.signals)) {
    const { k, unit, label } = scaleOf(s);
    const sc = (v: (number | null)[]) => v.map((x) => (typeof x === "number" && Number.isFinite(x) ? x * k : null));
    const sym = symbolOf(s);
    const defs: SeriesDef[] = [
      // Wide and pale under the models: where the corrected model matches it, both show.
      { label: `${sym} recording`, unit, color: "rgba(17, 24, 39, 0.45)", width: 4 },
      { label: `${sym} nominal model`, unit, color: "#dc2626", dash: [5, 3] },
      { label: `${sym} corrected model`, unit, color: "#2563eb" },
    ];
    const rec = sc(p.recording);
    const before = d.report.fit.before[s];
    const after = d.report.fit.after[s];
    const title = `${label} (${unit}): the recording, the nominal model and the corrected model; held-out RMS error ${fmt((before ?? NaN) * k, 3)} → ${fmt((after ?? NaN) * k, 3)} ${unit}`;
    let el: HTMLElement | null = null;
    const chart = interactivePlot(title, defs, [d.plot.t, rec, sc(p.nominal), sc(p.corrected)], 240, group, {
      plugins: [shadingPlugin(d.report.mismatch.filter((w) => w.signal === s), d.plot.held_out_from_s, () => el!)],
      yRange: rangeAround(rec),
    });
    el = chart.el;
    el.classList.add("diagnosis-chart");
    el.dataset.signal = s;
    wrap.append(el);
  }
  wrap.append(
    h(
      "p",
      { class: "hint legend-key" },
      h("span", { class: "swatch swatch-window", "aria-hidden": "true" }),
      " mismatch window of the nominal model (that signal)  ",
      h("span", { class: "swatch swatch-held", "aria-hidden": "true" }),
      " held out: not used for the fit, where the errors above are measured",
    ),
  );
  return wrap;
}

/** Everything the answer shows, in reading order. */
export function diagnosisView(d: Diagnosis): HTMLElement {
  const r = d.report;
  return h(
    "div",
    { class: "diagnosis" },
    verdictView(d),
    h("h3", {}, "What the model left out"),
    findingsView(d),
    r.remaining ? remainingView(r.remaining) : null,
    r.within_tolerances ? toleratedView(r.within_tolerances) : null,
    h("h3", {}, "Held-out error, before and after"),
    fitView(d),
    h("h3", {}, "Before and after, signal by signal"),
    h("p", { class: "hint" }, "Drag across a plot to zoom (or use the buttons, arrow keys, + and −); the plots zoom together. Click a legend entry to hide a line."),
    chartsView(d),
    windowsView(d),
    r.residual_analysis?.length ? h("h3", {}, "Residual analysis of the declared model") : null,
    r.residual_analysis?.length ? residualView(r.residual_analysis) : null,
    r.horizons?.length ? horizonsView(r.horizons) : null,
    h("details", {}, h("summary", {}, "The report as text"), h("pre", { class: "summary", id: "diagnosis-summary" }, d.summary)),
  );
}

// ---- the section with its button ------------------------------------------------

/** A number from an input within [lo, hi] (integer if asked), or the reason it is not. */
function readNumber(input: HTMLInputElement, name: string, lo: number, hi: number, integer: boolean): number | string {
  const raw = input.value.trim();
  const v = Number(raw);
  if (raw === "" || !Number.isFinite(v)) return `${name}: enter a number`;
  if (integer && !Number.isInteger(v)) return `${name}: must be a whole number`;
  if (v < lo || v > hi) return `${name}: must be between ${lo} and ${hi}`;
  return v;
}

/**
 * The "Diagnose mismatch" section of a finished job's results: options, the
 * button, and the diagnosis once the server answers.
 */
export function diagnosisSection(jobId: number, onRig: boolean): HTMLElement {
  const train = numberInput("train_fraction", 0.6, "0.05");
  train.min = "0.2";
  train.max = "0.9";
  const maxEffects = numberInput("max_effects", 3, "1");
  maxEffects.min = "1";
  maxEffects.max = "5";
  maxEffects.inputMode = "numeric";
  const status = statusBox();
  const out = h("div", { id: "diagnosis-result" });
  const button = h("button", { type: "submit", id: "diagnose" }, "Diagnose mismatch");
  const inputs: Record<string, HTMLInputElement> = { train_fraction: train, max_effects: maxEffects };

  const run = async (e: Event) => {
    e.preventDefault();
    for (const i of Object.values(inputs)) i.removeAttribute("aria-invalid");
    const tf = readNumber(train, "Train fraction", 0.2, 0.9, false);
    const me = readNumber(maxEffects, "Most effects", 1, 5, true);
    const bad = ([[train, tf], [maxEffects, me]] as [HTMLInputElement, number | string][]).find(([, v]) => typeof v === "string");
    if (bad) {
      bad[0].setAttribute("aria-invalid", "true");
      showError(status, bad[1]);
      bad[0].focus();
      return;
    }
    button.disabled = true;
    button.textContent = "Diagnosing…";
    section.setAttribute("aria-busy", "true");
    status.className = "status";
    status.textContent = "Replaying the run on the declared model, locating the mismatch and fitting the candidate effects: this takes a few seconds…";
    out.replaceChildren();
    try {
      const d = await api<Diagnosis>("POST", `/api/jobs/${jobId}/diagnose`, { train_fraction: tf, max_effects: me });
      status.className = "status ok";
      status.textContent = `Diagnosed: ${VERDICT[d.report.verdict]?.title ?? d.report.verdict}.`;
      out.append(diagnosisView(d));
    } catch (err) {
      if (err instanceof ApiError && err.field && inputs[err.field]) inputs[err.field].setAttribute("aria-invalid", "true");
      showError(status, err instanceof ApiError ? `The diagnosis failed: ${err.message}` : err);
    } finally {
      button.disabled = false;
      button.textContent = "Diagnose mismatch";
      section.removeAttribute("aria-busy");
    }
  };

  const section = h(
    "section",
    { class: "card", "aria-labelledby": "diagnosis-h", id: "diagnosis" },
    h("h2", { id: "diagnosis-h" }, "Mismatch diagnosis"),
    h(
      "p",
      {},
      onRig
        ? "Compare the rig's run with its virtual run: the run is replayed on the rig's declared model, the windows where they differ are located, and the physics the model leaves out is named and fitted on the first part of the run, then checked on the rest."
        : "This is a virtual run: diagnosing it checks the model's replay against the model's own run. Diagnose a rig's run to compare the rig with its virtual run.",
    ),
    h(
      "form",
      { class: "diagnose-form", onsubmit: run as EventListener, novalidate: true },
      h(
        "div",
        { class: "row2" },
        field("Train fraction", train, "Share of the run the effects are fitted on (0.2 to 0.9); the rest is held out to check them."),
        field("Most effects", maxEffects, "How many effects may be combined (1 to 5)."),
      ),
      h("p", { class: "buttons" }, button),
    ),
    status,
    out,
  );
  return section;
}
