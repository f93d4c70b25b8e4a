// The gradebook: per assignment, every student of the course with the attempt
// that counts (best or last, as the instructor chooses), and the CSV export
// for the learning management system.

import { api } from "../api";
import { assignmentName, loadAssignments, passbackText, type GradebookRow } from "../assignments-api";
import type { Ctx } from "../main";
import { field, fmt, fmtTime, h, select, showError, statusBox, table } from "../ui";

export async function gradebookPage(root: HTMLElement, ctx: Ctx): Promise<void> {
  root.append(h("h1", {}, "Gradebook"));
  const status = statusBox();
  const assignments = await loadAssignments();
  if (assignments.length === 0) {
    root.append(h("p", {}, "No assignments yet. ", h("a", { href: "#/assignments" }, "Create one.")));
    return;
  }
  const asg = select("assignment", assignments.map((a) => [String(a.id), assignmentName(a)]), ctx.query.get("assignment") ?? String(assignments[assignments.length - 1].id));
  const mode = select("mode", [["best", "Best attempt"], ["last", "Last attempt"]]);
  const current = () => assignments.find((a) => String(a.id) === asg.value)!;
  mode.value = current().gradebook;
  const exportLink = h("a", { class: "button", id: "export-csv", download: "" }, "Export CSV");
  const box = h("div", {});
  const refresh = async () => {
    const q = `gradebook=${mode.value}`;
    exportLink.href = `/api/assignments/${asg.value}/gradebook.csv?${q}`;
    exportLink.setAttribute("download", `gradebook-${asg.value}-${mode.value}.csv`);
    try {
      const { rows } = await api<{ rows: GradebookRow[] }>("GET", `/api/assignments/${asg.value}/gradebook?${q}`);
      box.replaceChildren(
        rows.length
          ? table(
              ["Rank", "Student", "Total", "Attempt counted", "Attempts", "Criteria version", "Graded", "Run", "LMS"],
              rows.map((r) => [
                r.rank === null ? "—" : String(r.rank),
                r.student,
                r.total === null ? "—" : `${fmt(r.total, 1)} / 100`,
                r.attempt === null ? "—" : String(r.attempt),
                String(r.attempts),
                r.version === null ? "—" : String(r.version),
                fmtTime(r.graded_at),
                r.job_id ? h("a", { href: `#/jobs/${r.job_id}` }, `#${r.job_id}`) : "—",
                passbackText(r.passback),
              ]),
              `${assignmentName(current())}: every student of the course, best first`,
            )
          : h("p", {}, "The course has no students yet."),
      );
    } catch (e) {
      showError(status, e);
    }
  };
  asg.addEventListener("change", () => {
    mode.value = current().gradebook;
    void refresh();
  });
  mode.addEventListener("change", () => void refresh());
  root.append(h("div", { class: "row5" }, field("Assignment", asg), field("Which attempt counts", mode)), h("p", {}, exportLink), box, status);
  await refresh();
}
