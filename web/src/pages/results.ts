// Results of a job: interactive plots of the recording with the virtual
// model's run of the same job overlaid, the metrics, the grade with its
// evidence, the recording as CSV (interchange format), and the mismatch
// diagnosis against the declared model (./diagnosis.ts).

import { api, apiText, finished, waitFinished, type Job } from "../api";
import { assignmentName, attemptOfJob, type GradeRecord } from "../assignments-api";
import { explainStop } from "../explain";
import type { Ctx } from "../main";
import { parseCsv, type Columns } from "../recording";
import { responsePlots } from "../response";
import { diagnosisSection } from "./diagnosis";
import { badge, fmt, fmtComplex, fmtTime, h, showError, statusBox, table, fmtValue } from "../ui";

const same = (a: unknown, b: unknown) => JSON.stringify(a) === JSON.stringify(b);

function sameGains(a: number[], b: number[]): boolean {
  if (a.length !== b.length) return false;
  return a.every((v, i) => Math.abs(v - b[i]) <= 1e-9 * Math.max(1, Math.abs(v)));
}

/** The virtual run of the same experiment: an existing one, or a new one. */
async function virtualTwin(job: Job, mayCreate: boolean): Promise<Job | null> {
  const mine = await api<Job[]>("GET", "/api/jobs?limit=100");
  const twin = mine.find(
    (j) =>
      j.id !== job.id &&
      j.target === "virtual" &&
      j.status === "done" &&
      j.configuration === job.configuration &&
      j.duration_s === job.duration_s &&
      same(j.reference, job.reference) &&
      sameGains(j.gains, job.gains),
  );
  if (twin) return twin;
  if (!mayCreate) return null;
  const created = await api<Job>(
    "POST",
    "/api/jobs",
    { target: "virtual", configuration: job.configuration, controller: { gains: job.gains }, reference: job.reference, duration_s: job.duration_s },
    { headers: { "Idempotency-Key": `twin-of-${job.id}` } },
  );
  return waitFinished(created.id);
}

function metricsList(m: Record<string, unknown> | null | undefined, id: string): HTMLElement {
  if (!m || Object.keys(m).length === 0) return h("p", {}, "No metrics.");
  return h(
    "dl",
    { class: "metrics", id },
    ...Object.entries(m).flatMap(([k, v]) => [h("dt", {}, k.replace(/_/g, " ")), h("dd", {}, fmtValue(v))]),
  );
}

/** A grading: the total (percent) and each criterion's value, rule and score (the evidence). */
function gradeView(g: GradeRecord): HTMLElement {
  const crit = g.score?.criteria ?? [];
  return h(
    "div",
    { id: "grade" },
    h("p", { class: "score" }, "Score: ", h("strong", {}, g.total === null ? "—" : `${fmt(g.total, 1)} / 100`), ` (criteria version ${g.version})`),
    crit.length
      ? table(
          ["Criterion (metric)", "Value", "Rule", "Weight", "Score (0–1)", "Points"],
          crit.map((c) => [
            c.metric.replace(/_/g, " "),
            c.value === null ? "—" : fmt(c.value, 4),
            c.note || "—",
            String(c.weight),
            fmt(c.score, 2),
            fmt(c.points, 1),
          ]),
          "How the grade was computed: the evidence",
        )
      : null,
    g.metrics ? h("details", {}, h("summary", {}, "All metrics of the graded run"), metricsList(g.metrics, "grade-metrics")) : null,
  );
}

export async function resultsPage(root: HTMLElement, ctx: Ctx): Promise<void> {
  const id = Number(ctx.params.id);
  const job = await api<Job>("GET", `/api/jobs/${id}`);
  const head = h(
    "div",
    { class: "card" },
    h("h1", {}, `Experiment #${id}: results`),
    h(
      "p",
      {},
      badge(job.status),
      ` ${job.configuration} on ${job.target === "virtual" ? "the virtual model" : `rig ${job.target}`}, by ${job.owner.name}, ${fmtTime(job.finished_at ?? job.created_at)}.`,
    ),
    h("p", {}, "K = [", job.gains.map((k) => fmt(k, 3)).join(", "), "]"),
    job.closed_loop_poles ? h("p", {}, "Closed-loop eigenvalues: ", job.closed_loop_poles.map((e) => fmtComplex(e.re, e.im)).join(", ")) : null,
    explainStop(job.stopped) !== null ? h("p", { class: "status error" }, explainStop(job.stopped)) : null,
    job.error ? h("p", { class: "status error" }, job.error) : null,
    h(
      "p",
      { class: "buttons" },
      h("a", { class: "button", id: "download-csv", href: `/api/jobs/${id}/recording.csv`, download: `job-${id}.csv` }, "Download the recording (CSV)"),
      h("a", { class: "button secondary", href: `/api/jobs/${id}/recording.json`, download: `job-${id}.json` }, "Sidecar (JSON)"),
      h("a", { class: "button secondary", href: `#/jobs/${id}/live` }, "Replay live"),
    ),
  );
  const plotsBox = h("section", { "aria-labelledby": "plots-h" }, h("h2", { id: "plots-h" }, "Recording"));
  const plotsStatus = statusBox();
  plotsBox.append(plotsStatus);
  const metricsBox = h("section", { class: "card", "aria-labelledby": "metrics-h" }, h("h2", { id: "metrics-h" }, "Metrics"), metricsList(job.metrics, "metrics"));
  const gradeBox = h("section", { class: "card", "aria-labelledby": "grade-h" }, h("h2", { id: "grade-h" }, "Grade"));
  const telBox = job.telemetry
    ? h("section", { class: "card", "aria-labelledby": "tel-h" }, h("h2", { id: "tel-h" }, "Timing telemetry"), metricsList(job.telemetry, "telemetry"))
    : null;
  root.append(head, plotsBox, h("div", { class: "grid" }, metricsBox, gradeBox, telBox));

  // Grade: when this job was an attempt at an assignment, its latest grade
  // (criteria, values, scores: the evidence) and how many re-gradings it had.
  gradeBox.append(h("p", {}, "Looking for the assignment this run belongs to…"));
  void attemptOfJob(id)
    .then((found) => {
      gradeBox.lastElementChild?.remove();
      if (!found) {
        gradeBox.append(h("p", {}, "This experiment is not an attempt at an assignment, so it has no grade."));
        return;
      }
      const { assignment, attempt } = found;
      gradeBox.append(h("p", {}, `${assignmentName(assignment)}, attempt ${attempt.number}.`));
      const g = attempt.grade;
      if (!g) gradeBox.append(h("p", {}, "Not graded yet: the grade appears when the run has ended."));
      else {
        if (g.error) gradeBox.append(h("p", { class: "status error" }, `Not graded: ${g.error}`));
        if (g.note) gradeBox.append(h("p", { class: "hint" }, g.note));
        gradeBox.append(gradeView(g));
        if (attempt.history.length > 1) gradeBox.append(h("p", { class: "hint" }, `Graded ${attempt.history.length} times (the criteria changed); this is the latest.`));
      }
    })
    .catch((e) => {
      gradeBox.lastElementChild?.remove();
      showError(gradeBox.appendChild(h("p", {})), e);
    });

  plotsStatus.textContent = "Loading the recording…";
  let run: Columns;
  try {
    run = parseCsv(await apiText(`/api/jobs/${id}/recording.csv`));
  } catch (e) {
    showError(plotsStatus, e);
    return;
  }
  // A finished run with a recording can be diagnosed against its declared model.
  if (finished(job)) root.append(diagnosisSection(id, job.target !== "virtual"));
  let overlay: Columns | null = null;
  let note = "This run is itself the virtual model's run.";
  if (job.target !== "virtual") {
    plotsStatus.textContent = "Loading the virtual model's run of the same job…";
    try {
      const twin = await virtualTwin(job, job.owner.id === ctx.me.id);
      if (twin) {
        overlay = parseCsv(await apiText(`/api/jobs/${twin.id}/recording.csv`));
        note = `Dotted grey: the virtual model's run of the same controller and reference (job #${twin.id}).`;
      } else note = "No virtual run of this job to compare with.";
    } catch (e) {
      note = `The virtual run could not be loaded: ${e instanceof Error ? e.message : String(e)}`;
    }
  }
  plotsStatus.className = "status";
  plotsStatus.textContent = `${note} Drag across a plot to zoom, use the wheel or the buttons to zoom and pan, click a legend entry to hide it.`;
  plotsBox.append(responsePlots(run, overlay));
}

