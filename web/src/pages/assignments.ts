// Assignments: the experiment every attempt runs, the rules, and the
// criteria it is graded by (a metric, a threshold or a scoring band, a weight).

import { allPages, api, type CourseItem } from "../api";
import { assignmentName, loadAssignments, type Assignment, type AssignmentSpec, type Criterion } from "../assignments-api";
import type { Ctx } from "../main";
import { field, fmtTime, fromLocalInput, h, numberInput, select, showError, showOk, statusBox, table, toLocalInput, handler } from "../ui";

export const METRICS: [string, string][] = [
  ["settling_time_s", "Settling time (s)"],
  ["overshoot_pct", "Overshoot (%)"],
  ["rise_time_s", "Rise time (s)"],
  ["steady_state_error_m", "Steady-state error (m)"],
  ["pendulum_max_dev_rad", "Max pendulum deviation (rad)"],
  ["pendulum_rms_dev_rad", "RMS pendulum deviation (rad)"],
  ["force_rms_n", "RMS force (N)"],
  ["force_peak_n", "Peak force (N)"],
  ["saturation_fraction", "Time in saturation (fraction)"],
  ["lqr_cost", "LQR cost J (eq. 24)"],
  ["recovery_time_s", "Recovery after the disturbance (s)"],
  ["supervisor_stopped", "Stopped by the supervisor (yes/no)"],
  ["time_to_upright_s", "Swing-up: time to upright (s)"],
  ["stayed_balanced", "Swing-up: stayed balanced (yes/no)"],
];

function criterionRow(c: Criterion, onRemove: (row: HTMLElement) => void): HTMLElement {
  const metric = select("metric", METRICS, c.metric);
  const rule = select(
    "rule",
    [
      ["band", "Band: full score at … zero at …"],
      ["at_most", "At most"],
      ["at_least", "At least"],
      ["equals", "Equals (yes/no)"],
    ],
    c.at_most !== undefined ? "at_most" : c.at_least !== undefined ? "at_least" : c.equals !== undefined ? "equals" : "band",
  );
  const a = numberInput("a", c.full ?? c.at_most ?? c.at_least ?? "");
  const b = numberInput("b", c.zero ?? "");
  const yes = select("equals", [["false", "no"], ["true", "yes"]], String(c.equals ?? false));
  const weight = numberInput("weight", c.weight ?? 1);
  const fa = field("Full score at", a);
  const fb = field("Zero score at", b);
  const fy = field("Value", yes);
  const show = () => {
    const r = rule.value;
    fa.hidden = r === "equals";
    fb.hidden = r !== "band";
    fy.hidden = r !== "equals";
    fa.querySelector("label")!.textContent = r === "band" ? "Full score at" : r === "at_most" ? "Limit (at most)" : "Limit (at least)";
  };
  rule.addEventListener("change", show);
  const remove = h("button", { type: "button", class: "small danger" }, "Remove");
  const row = h("fieldset", { class: "criterion" }, h("legend", {}, "Criterion"), h("div", { class: "row5" }, field("Metric", metric), field("Rule", rule), fa, fb, fy, field("Weight", weight)), remove);
  remove.addEventListener("click", () => onRemove(row));
  show();
  (row as unknown as { read: () => Criterion }).read = () => {
    const out: Criterion = { metric: metric.value, weight: Number(weight.value) };
    const num = (el: HTMLInputElement, what: string) => {
      const v = Number(el.value);
      if (el.value.trim() === "" || !Number.isFinite(v)) {
        el.focus();
        throw new Error(`Criterion "${metric.selectedOptions[0].text}": ${what} must be a number.`);
      }
      return v;
    };
    if (rule.value === "band") {
      out.full = num(a, "the full-score value");
      out.zero = num(b, "the zero-score value");
    } else if (rule.value === "at_most") out.at_most = num(a, "the limit");
    else if (rule.value === "at_least") out.at_least = num(a, "the limit");
    else out.equals = yes.value === "true";
    return out;
  };
  return row;
}

export async function assignmentsPage(root: HTMLElement, _ctx: Ctx): Promise<void> {
  root.append(h("h1", {}, "Assignments"));
  const status = statusBox();
  const listBox = h("div", {}, h("p", {}, "Loading…"));
  const courses = await allPages<CourseItem>("/api/courses");


  // --- the form (create, or edit the one picked from the list)
  let editing: Assignment | null = null;
  const titleIn = h("input", { name: "title", required: true });
  const course = select("course", courses.map((c) => [String(c.id), c.name]));
  const config = select("configuration", [["inverted", "Inverted"], ["gantry", "Gantry"], ["swing_up", "Swing-up"]], "inverted");
  const refKind = select("reference-kind", [["square", "Square"], ["step", "Step"], ["sine", "Sine"], ["zero", "Hold at 0"]], "square");
  const amp = numberInput("amplitude", 0.03);
  const period = numberInput("period", 10);
  const duration = numberInput("duration_s", 20);
  const runsOn = select("runs_on", [["virtual", "Virtual model"], ["rig", "A rig"], ["virtual_then_rig", "Virtual, then the rig if safe"]], "virtual");
  const deadline = h("input", { type: "datetime-local", name: "deadline" });
  const attempts = numberInput("max_attempts", 5, "1");
  const policy = select("gradebook", [["best", "Best attempt counts"], ["last", "Last attempt counts"]], "best");
  const distKind = select("disturbance", [["", "None"], ["force_pulse", "Force pulse on the cart"], ["rod_tap", "Tap on the rod"]], "");
  const distAt = numberInput("dist-at", 5);
  const distDur = numberInput("dist-duration", 0.05);
  const distSize = numberInput("dist-size", 2);
  const fDist = h("div", { class: "row5" }, field("At (s)", distAt), field("Lasting (s)", distDur), field("Size (N or N m)", distSize));
  distKind.addEventListener("change", () => (fDist.hidden = !distKind.value));
  fDist.hidden = true;
  const crits = h("div", { class: "criteria" });
  const addCrit = (c: Criterion) => crits.append(criterionRow(c, (row) => row.remove()));
  const addBtn = h("button", { type: "button", class: "secondary" }, "Add a criterion");
  addBtn.addEventListener("click", () => addCrit({ metric: "pendulum_max_dev_rad", full: 0.05, zero: 0.2 }));
  const formTitle = h("h2", { id: "asg-form-h" }, "New assignment");
  const saveBtn = h("button", { type: "submit", id: "save-assignment" }, "Create assignment");
  const resetDefaults = () => {
    editing = null;
    keep = {};
    course.disabled = false;
    formTitle.textContent = "New assignment";
    saveBtn.textContent = "Create assignment";
    titleIn.value = "";
    crits.replaceChildren();
    addCrit({ metric: "pendulum_max_dev_rad", weight: 2, full: 0.04, zero: 0.2 });
    addCrit({ metric: "supervisor_stopped", weight: 3, equals: false });
  };
  const fill = (a: Assignment) => {
    const x = a.spec;
    editing = a;
    formTitle.textContent = `Edit: ${assignmentName(a)} (version ${a.version})`;
    saveBtn.textContent = "Save as a new version";
    titleIn.value = x.title;
    course.value = String(a.course_id);
    course.disabled = true;
    policy.value = a.gradebook;
    config.value = x.configuration;
    const ref = (x.reference ?? { kind: "zero" }) as Record<string, number | string>;
    refKind.value = String(ref.kind);
    if (typeof ref.amplitude === "number") amp.value = String(ref.amplitude);
    if (typeof ref.period === "number") period.value = String(ref.period);
    duration.value = String(x.duration_s);
    runsOn.value = x.runs_on ?? "virtual";
    deadline.value = x.deadline ? toLocalInput(x.deadline) : "";
    attempts.value = x.max_attempts ? String(x.max_attempts) : "";
    distKind.value = x.disturbance?.kind ?? "";
    fDist.hidden = !distKind.value;
    if (x.disturbance) {
      distAt.value = String(x.disturbance.at);
      distDur.value = String(x.disturbance.duration_s);
      distSize.value = String(x.disturbance.force_n ?? x.disturbance.torque_nm);
    }
    keep = { metrics: x.metrics, supervisor: x.supervisor, description: x.description };
    crits.replaceChildren();
    for (const c of x.criteria ?? []) addCrit(c);
    titleIn.focus();
  };
  // Settings the form does not edit, kept as they were.
  let keep: Partial<AssignmentSpec> = {};

  const body = (): AssignmentSpec => {
    if (!titleIn.value.trim()) {
      titleIn.focus();
      throw new Error("Give the assignment a title.");
    }
    const ref: Record<string, unknown> = { kind: refKind.value };
    if (refKind.value !== "zero") ref.amplitude = Number(amp.value);
    if (refKind.value === "square" || refKind.value === "sine") ref.period = Number(period.value);
    if (refKind.value === "step") ref.at = 1;
    const out: AssignmentSpec = {
      ...keep,
      title: titleIn.value.trim(),
      configuration: config.value,
      reference: ref,
      duration_s: Number(duration.value),
      runs_on: runsOn.value as AssignmentSpec["runs_on"],
      criteria: Array.from(crits.children).map((r) => (r as unknown as { read: () => Criterion }).read()),
    };
    if (deadline.value) out.deadline = fromLocalInput(deadline.value);
    if (attempts.value) out.max_attempts = Number(attempts.value);
    if (distKind.value) {
      const size = Number(distSize.value);
      out.disturbance = { kind: distKind.value, at: Number(distAt.value), duration_s: Number(distDur.value), ...(distKind.value === "force_pulse" ? { force_n: size } : { torque_nm: size }) };
    }
    // The LQR cost of eq. 24 needs its Q and R: the paper's, unless kept from before.
    if (out.criteria.some((c) => c.metric === "lqr_cost") && !(out.metrics && "lqr_q" in out.metrics)) {
      out.metrics = { ...out.metrics, lqr_q: [200, 0, 500, 0, 1300], lqr_r: 0.35 };
    }
    return out;
  };

  const form = h(
    "form",
    { class: "card", "aria-labelledby": "asg-form-h", novalidate: true },
    formTitle,
    h("div", { class: "row2" }, field("Title", titleIn), field("Course", course)),
    h("div", { class: "row5" }, field("Configuration", config), field("Reference", refKind), field("Amplitude (m)", amp), field("Period (s)", period), field("Duration (s)", duration)),
    h("div", { class: "row5" }, field("Runs on", runsOn), field("Deadline", deadline), field("Most attempts", attempts), field("Gradebook", policy), field("Disturbance", distKind)),
    fDist,
    h("h3", {}, "Criteria"),
    crits,
    h("div", { class: "buttons" }, addBtn, saveBtn, h("button", { type: "button", class: "secondary", onclick: () => resetDefaults() }, "New instead")),
  );
  form.addEventListener("submit", handler(async (e) => {
    e.preventDefault();
    try {
      const b = body();
      let done: string;
      if (editing) {
        const a = await api<Assignment>("PUT", `/api/assignments/${editing.id}`, b);
        if (policy.value !== editing.gradebook) await api("PATCH", `/api/assignments/${editing.id}`, { gradebook: policy.value });
        const rg = await api<{ regraded: number }>("POST", `/api/assignments/${editing.id}/regrade`);
        done = `Saved "${b.title}" as version ${a.version}; ${rg.regraded} attempts re-graded (their earlier grades stay in the history).`;
      } else {
        if (!course.value) throw new Error("Create a course first (Students & courses).");
        const a = await api<Assignment>("POST", `/api/courses/${course.value}/assignments?gradebook=${policy.value}`, b);
        done = `Assignment "${assignmentName(a)}" created.`;
      }
      resetDefaults();
      await refresh();
      showOk(status, done);
    } catch (err) {
      showError(status, err);
    }
  }));

  const courseName = (id: number) => courses.find((c) => c.id === id)?.name ?? `course ${id}`;
  const refresh = async () => {
    try {
      const as = await loadAssignments();
      listBox.replaceChildren(
        as.length
          ? table(
              ["Assignment", "Course", "Configuration", "Runs on", "Deadline", "Attempts", "Version", ""],
              as.map((a) => [
                assignmentName(a),
                courseName(a.course_id),
                a.spec.configuration,
                (a.spec.runs_on ?? "virtual").replace(/_/g, " "),
                fmtTime(a.spec.deadline ?? null),
                String(a.spec.max_attempts ?? "∞"),
                String(a.version),
                h(
                  "span",
                  { class: "actions" },
                  h("button", { type: "button", class: "small", onclick: () => fill(a) }, "Edit"),
                  " ",
                  h("a", { href: `#/gradebook?assignment=${a.id}` }, "Gradebook"),
                ),
              ]),
            )
          : h("p", {}, "No assignments yet."),
      );
    } catch (e) {
      showError(listBox, e);
    }
  };
  resetDefaults();
  root.append(listBox, form, status);
  await refresh();
}
