// The controller form: configuration, one of the three ways to give the
// controller, the reference, the duration and the target. "Preview" runs the
// same experiment on the virtual model first (a virtual job: the server
// designs K, reports the closed-loop eigenvalues and simulates the response),
// so the student sees what the rig would do before spending rig time.

import {
  api,
  ApiError,
  apiText,
  idempotencyKey,
  waitFinished,
  type Configuration,
  type Controller,
  type Job,
  type JobSpec,
  type Reference,
} from "../api";
import { explainEigen, explainError, explainStop } from "../explain";
import type { Ctx } from "../main";
import { framesToColumns, parseCsv } from "../recording";
import { responsePlots } from "../response";
import { field, fmt, fmtComplex, h, numberInput, select, showError, statusBox, table, fmtValue, handler } from "../ui";
import { assignmentName, type Assignment, type Attempt } from "../assignments-api";
import { loadRigs } from "./dashboard";

// The paper's designs (shared/spec/paper-reference.md) as starting points.
const DEFAULTS: Record<string, { gains: number[]; poles: [number, number][]; q: number[]; r: number }> = {
  gantry: {
    gains: [134.67, 45.15, -55.6, 4.09, -146.18],
    poles: [[-6, 0], [-13, 0], [-14, 0], [-2, 1.6], [-2, -1.6]],
    q: [200, 0, 500, 0, 1300],
    r: 0.35,
  },
  inverted: {
    gains: [-67.25, -38.33, 95.73, 13.07, 60.94],
    poles: [[-11.7, 8.3], [-11.7, -8.3], [-1.8, 1.9], [-1.8, -1.9], [-2.1, 0]],
    q: [200, 0, 500, 0, 1300],
    r: 0.35,
  },
};
DEFAULTS.swing_up = DEFAULTS.inverted;
DEFAULTS.cart_only = { ...DEFAULTS.gantry, gains: [134.67, 45.15, 0, 0, -146.18] };

const STATE_NAMES = ["x (m)", "ẋ (m/s)", "θ or φ (rad)", "θ̇ (rad/s)", "w = ∫(r − x) (m s)"];

export async function submitPage(root: HTMLElement, ctx: Ctx): Promise<void> {
  const rigs = await loadRigs().catch(() => []);
  const asgId = ctx.query.get("assignment");
  let assignment: Assignment | null = null;
  if (asgId) assignment = await api<Assignment>("GET", `/api/assignments/${asgId}`);

  // --- configuration and target
  const config = select(
    "configuration",
    [
      ["inverted", "Inverted (balance upright)"],
      ["gantry", "Gantry (crane, hanging down)"],
      ["swing_up", "Swing-up, then balance"],
      ["cart_only", "Cart only (rod removed)"],
    ],
    "inverted",
  );
  const target = select("target", [["virtual", "Virtual model (runs at once)"], ...rigs.map((r): [string, string] => [r.name, `Rig ${r.name} (${r.status})`])], rigs[0]?.name ?? "virtual");

  // --- controller: three ways
  const kind = { value: "lqr" as "gains" | "poles" | "lqr" };
  const radios = (["gains", "poles", "lqr"] as const).map((k) =>
    h("input", { type: "radio", name: "ctl-kind", value: k, id: `ctl-${k}`, checked: k === "lqr" }),
  );
  const radioLabels = ["Gains K", "Desired closed-loop poles", "LQR weights Q and R"];
  const gains = STATE_NAMES.map((_, i) => numberInput(`k${i + 1}`, DEFAULTS.inverted.gains[i]));
  const poleRe = DEFAULTS.inverted.poles.map((p, i) => numberInput(`pole${i + 1}-re`, p[0]));
  const poleIm = DEFAULTS.inverted.poles.map((p, i) => numberInput(`pole${i + 1}-im`, p[1]));
  const q = STATE_NAMES.map((_, i) => numberInput(`q${i + 1}`, DEFAULTS.inverted.q[i]));
  const r = numberInput("r", DEFAULTS.inverted.r);
  r.min = "0";

  const gainsBox = h(
    "div",
    { class: "ctl-panel", id: "panel-gains" },
    h("p", { class: "hint" }, "u = −K [x, ẋ, θ − θ_eq, θ̇, w]; for the inverted configuration θ − π is used."),
    h("div", { class: "row5" }, ...gains.map((g, i) => field(`K${i + 1} · ${STATE_NAMES[i]}`, g))),
  );
  const polesBox = h(
    "div",
    { class: "ctl-panel", id: "panel-poles" },
    h("p", { class: "hint" }, "Five poles in rad/s; complex poles come in conjugate pairs (a + bi and a − bi)."),
    h(
      "div",
      { class: "row5" },
      ...poleRe.map((p, i) => h("fieldset", { class: "pole" }, h("legend", {}, `Pole ${i + 1}`), field("real", p), field("imaginary", poleIm[i]))),
    ),
  );
  const lqrBox = h(
    "div",
    { class: "ctl-panel", id: "panel-lqr" },
    h("p", { class: "hint" }, "Minimises ∫ (zᵀ Q z + R u²) dt for the augmented state z; Q is diagonal here, R > 0."),
    h("div", { class: "row5" }, ...q.map((g, i) => field(`Q${i + 1}${i + 1} · ${STATE_NAMES[i]}`, g))),
    h("div", { class: "row5" }, field("R (1/N²)", r)),
  );
  const panels = { gains: gainsBox, poles: polesBox, lqr: lqrBox };
  const showPanel = () => {
    for (const [k, el] of Object.entries(panels)) el.hidden = k !== kind.value;
  };
  radios.forEach((rb) =>
    rb.addEventListener("change", () => {
      kind.value = rb.value as typeof kind.value;
      showPanel();
    }),
  );
  showPanel();

  const fillDefaults = () => {
    const d = DEFAULTS[config.value];
    gains.forEach((g, i) => (g.value = String(d.gains[i])));
    poleRe.forEach((p, i) => (p.value = String(d.poles[i][0])));
    poleIm.forEach((p, i) => (p.value = String(d.poles[i][1])));
    q.forEach((g, i) => (g.value = String(d.q[i])));
    r.value = String(d.r);
  };
  config.addEventListener("change", fillDefaults);

  // --- reference and duration
  const refKind = select(
    "reference-kind",
    [
      ["square", "Square wave"],
      ["sine", "Sine"],
      ["step", "Step"],
      ["zero", "Hold at the centre"],
      ["samples", "My own samples"],
    ],
    "square",
  );
  const amp = numberInput("amplitude", 0.03);
  const period = numberInput("period", 10);
  const at = numberInput("at", 1);
  const dt = numberInput("dt", 0.01);
  const samples = h("textarea", { name: "values", rows: "3", placeholder: "0, 0.01, 0.02, 0.02, …" });
  const duration = numberInput("duration_s", 10);
  const fAmp = field("Amplitude (m)", amp, "At most 0.13 m: the track's soft limit.");
  const fPeriod = field("Period (s)", period);
  const fAt = field("Step time (s)", at);
  const fDt = field("Sample spacing dt (s)", dt);
  const fSamples = field("Reference samples (m), separated by commas or spaces", samples, "Up to 60 s of samples.");
  const showRef = () => {
    const k = refKind.value;
    fAmp.hidden = k === "zero" || k === "samples";
    fPeriod.hidden = !(k === "square" || k === "sine");
    fAt.hidden = k !== "step";
    fDt.hidden = fSamples.hidden = k !== "samples";
  };
  refKind.addEventListener("change", showRef);
  showRef();

  // An attempt runs the assignment's experiment: only the controller (and the
  // rig, when it runs on one) are the student's to choose.
  if (assignment) {
    const a = assignment.spec;
    config.value = a.configuration;
    fillDefaults();
    const ref = (a.reference ?? { kind: "zero" }) as Record<string, number | string>;
    refKind.value = String(ref.kind);
    if (typeof ref.amplitude === "number") amp.value = String(ref.amplitude);
    if (typeof ref.period === "number") period.value = String(ref.period);
    if (typeof ref.at === "number") at.value = String(ref.at);
    showRef();
    duration.value = String(a.duration_s);
    if ((a.runs_on ?? "virtual") === "virtual") target.value = "virtual";
    else if (target.value === "virtual" && rigs[0]) target.value = rigs[0].name;
    for (const el of [config, refKind, amp, period, at, dt, samples, duration, target]) el.disabled = true;
    if (a.runs_on && a.runs_on !== "virtual") target.disabled = rigs.length <= 1;
  }

  const num = (el: HTMLInputElement, name: string): number => {
    const v = Number(el.value);
    if (el.value.trim() === "" || !Number.isFinite(v)) {
      el.setAttribute("aria-invalid", "true");
      el.focus();
      throw new Error(`"${name}" must be a number.`);
    }
    el.removeAttribute("aria-invalid");
    return v;
  };

  const controller = (): Controller => {
    if (kind.value === "gains") return { gains: gains.map((g, i) => num(g, `K${i + 1}`)) };
    if (kind.value === "poles") return { poles: poleRe.map((p, i) => [num(p, `pole ${i + 1} real`), num(poleIm[i], `pole ${i + 1} imaginary`)]) };
    return { lqr: { q: q.map((g, i) => num(g, `Q${i + 1}${i + 1}`)), r: num(r, "R") } };
  };
  const reference = (): Reference => {
    switch (refKind.value) {
      case "zero":
        return { kind: "zero" };
      case "step":
        return { kind: "step", amplitude: num(amp, "amplitude"), at: num(at, "step time") };
      case "samples": {
        const values = samples.value.split(/[\s,;]+/).filter(Boolean).map(Number);
        if (values.length === 0 || values.some((v) => !Number.isFinite(v))) {
          samples.focus();
          throw new Error("The reference samples must be numbers, in metres.");
        }
        return { kind: "samples", dt: num(dt, "dt"), values };
      }
      default:
        return { kind: refKind.value as "square" | "sine", amplitude: num(amp, "amplitude"), period: num(period, "period") };
    }
  };
  const spec = (tgt: string): JobSpec => {
    const s: JobSpec = {
      target: tgt,
      configuration: config.value as Configuration,
      controller: controller(),
      reference: reference(),
      duration_s: num(duration, "duration"),
    };
    return s;
  };

  // Map a server field path back to the control, so the error is next to it.
  const fieldInput = (path: string | undefined): HTMLElement | null => {
    if (!path) return null;
    const m = /^controller\.gains(?:\[(\d)\])?/.exec(path);
    if (m) return gains[Number(m[1] ?? 0)];
    if (path.startsWith("controller.poles")) return poleRe[0];
    if (path === "controller.lqr.r") return r;
    if (path.startsWith("controller.lqr.q")) return q[0];
    const direct: Record<string, HTMLElement> = {
      target,
      configuration: config,
      "reference.kind": refKind,
      "reference.amplitude": amp,
      "reference.period": period,
      "reference.at": at,
      "reference.dt": dt,
      duration_s: duration,
    };
    if (direct[path]) return direct[path];
    if (path.startsWith("reference.values")) return samples;
    return null;
  };

  const previewTitle = h("h2", { id: "preview-h" }, "Preview on the virtual model");
  const previewBox = h("section", { class: "card", "aria-labelledby": "preview-h", hidden: true }, previewTitle);
  const previewBody = h("div", {});
  previewBox.append(previewBody);
  const status = statusBox();

  const showProblem = (e: unknown) => {
    if (e instanceof ApiError) {
      const body = e.body;
      const msg = explainError(body?.error, body?.field, body?.reason ?? e.message);
      status.className = "status error";
      status.replaceChildren(h("strong", {}, msg));
      const el = fieldInput(body?.field);
      if (el) {
        el.setAttribute("aria-invalid", "true");
        el.focus();
      }
      if (body?.simulation) {
        const sim = body.simulation;
        const why = explainStop(sim.stopped);
        previewBox.hidden = false;
        previewTitle.textContent = "Why: the run simulated on the rig's model";
        previewBody.replaceChildren(
          h("p", { class: "status error" }, why ?? `On the rig's model this controller is unsafe: ${body.reason}.`),
          responsePlots(framesToColumns(sim.frames)),
        );
      }
    } else {
      showError(status, e);
    }
  };
  const clearInvalid = () => root.querySelectorAll("[aria-invalid]").forEach((el) => el.removeAttribute("aria-invalid"));

  const previewBtn = h("button", { type: "button", id: "preview" }, "Preview: design and simulate");
  const submitBtn = h("button", { type: "submit", id: "submit" }, "Submit experiment");

  previewBtn.addEventListener("click", handler(async () => {
    clearInvalid();
    previewBtn.disabled = true;
    status.className = "status";
    status.textContent = "Designing and simulating on the virtual model…";
    try {
      const s = spec("virtual"); // a preview is a plain virtual job, not an attempt
      const created = await api<Job>("POST", "/api/jobs", s, { headers: { "Idempotency-Key": idempotencyKey() } });
      const job = await waitFinished(created.id);
      const csv = await apiText(`/api/jobs/${job.id}/recording.csv`).catch(() => null);
      renderPreview(job, csv ? parseCsv(csv) : null);
      status.className = "status ok";
      status.textContent = `Preview ready (virtual job #${job.id}). If it looks right, submit it to ${target.value === "virtual" ? "the virtual model" : `rig ${target.value}`}.`;
    } catch (e) {
      showProblem(e);
    } finally {
      previewBtn.disabled = false;
    }
  }));

  const renderPreview = (job: Job, run: ReturnType<typeof parseCsv> | null) => {
    previewBox.hidden = false;
    previewTitle.textContent = "Preview on the virtual model";
    const K = job.gains;
    const ev = job.closed_loop_poles ?? [];
    const m = job.metrics ?? {};
    const stop = explainStop(job.stopped);
    previewBody.replaceChildren(
      h("h3", {}, "Designed gains K"),
      table(
        STATE_NAMES.map((n, i) => `K${i + 1} · ${n}`),
        [K.map((k) => fmt(k, 3))],
      ),
      h("h3", {}, "Closed-loop eigenvalues"),
      ev.length
        ? h("ul", { class: "eigen", id: "eigenvalues" }, ...ev.map((e) => h("li", { class: e.re >= 0 ? "bad" : "" }, fmtComplex(e.re, e.im))))
        : h("p", {}, "The server did not report eigenvalues for this configuration."),
      h("p", {}, explainEigen(ev)),
      stop ? h("p", { class: "status error" }, stop) : h("p", { class: "status ok" }, "The simulated run stays inside the limits."),
      h(
        "dl",
        { class: "metrics" },
        ...Object.entries(m).flatMap(([k, v]) => [h("dt", {}, k.replace(/_/g, " ")), h("dd", {}, fmtValue(v))]),
      ),
      h("h3", {}, "Simulated response"),
      run ? responsePlots(run) : h("p", {}, "No recording for this preview."),
    );
  };

  const form = h(
    "form",
    { class: "card", "aria-labelledby": "new-h", novalidate: true },
    h("h1", { id: "new-h" }, assignment ? `Attempt: ${assignmentName(assignment)}` : "New experiment"),
    assignment
      ? h(
          "p",
          { class: "hint" },
          `The experiment is set by the assignment${assignment.spec.deadline ? `; deadline ${new Date(assignment.spec.deadline).toLocaleString()}` : ""}${assignment.spec.max_attempts ? `; at most ${assignment.spec.max_attempts} attempts` : ""}. Preview runs do not count as attempts.`,
        )
      : null,
    h("div", { class: "row2" }, field("Configuration", config), field("Run on", target, "A rig job is first simulated on the rig's model; an unsafe controller is refused.")),
    h(
      "fieldset",
      {},
      h("legend", {}, "Controller"),
      h("div", { class: "radios", role: "radiogroup", "aria-label": "How the controller is given" }, ...radios.map((rb, i) => h("label", { for: rb.id, class: "radio" }, rb, radioLabels[i]))),
      gainsBox,
      polesBox,
      lqrBox,
    ),
    h(
      "fieldset",
      {},
      h("legend", {}, "Reference for the cart position"),
      h("div", { class: "row5" }, field("Kind", refKind), fAmp, fPeriod, fAt, fDt),
      fSamples,
    ),
    h("div", { class: "row5" }, field("Duration (s)", duration, "At most 60 s.")),
    h("div", { class: "buttons" }, previewBtn, submitBtn),
    status,
  );
  form.addEventListener("submit", handler(async (e) => {
    e.preventDefault();
    clearInvalid();
    submitBtn.disabled = true;
    status.className = "status";
    status.textContent = "Submitting…";
    try {
      let job: Job;
      if (assignment) {
        const body: Record<string, unknown> = { controller: controller() };
        if (target.value !== "virtual") body.target = target.value;
        const att = await api<Attempt & { job: Job }>("POST", `/api/assignments/${assignment.id}/attempts`, body);
        job = att.job;
      } else {
        job = await api<Job>("POST", "/api/jobs", spec(target.value), { headers: { "Idempotency-Key": idempotencyKey() } });
      }
      location.hash = `#/jobs/${job.id}/live`;
    } catch (err) {
      showProblem(err);
    } finally {
      submitBtn.disabled = false;
    }
  }));
  root.append(form, previewBox);
}
