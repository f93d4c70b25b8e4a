import { api, apiPage, finished, type Job, type Page, type Rig, type Slot } from "../api";
import { assignmentName, loadAssignments, type StudentGrade } from "../assignments-api";
import type { Ctx } from "../main";
import { badge, fmt, fmtTime, h, showError, statusBox, table } from "../ui";

export async function loadRigs(): Promise<Rig[]> {
  return api<Rig[]>("GET", "/api/rigs");
}

export async function loadSlots(rigs: Rig[]): Promise<Slot[]> {
  const all = await Promise.all(rigs.map((r) => api<Slot[]>("GET", `/api/rigs/${encodeURIComponent(r.name)}/slots`)));
  return all.flat().sort((a, b) => a.start.localeCompare(b.start));
}

function jobRow(j: Job): (Node | string)[] {
  const pos = j.position;
  const done = finished(j);
  return [
    h("a", { href: `#/jobs/${j.id}${done ? "" : "/live"}` }, `#${j.id}`),
    fmtTime(j.created_at),
    j.target,
    j.configuration,
    badge(j.status),
    pos === null ? "—" : String(pos + 1),
    h(
      "span",
      { class: "actions" },
      h("a", { href: `#/jobs/${j.id}/live` }, "Live"),
      " ",
      done ? h("a", { href: `#/jobs/${j.id}` }, "Results") : null,
    ),
  ];
}

export async function dashboardPage(root: HTMLElement, ctx: Ctx): Promise<void> {
  const jobsBox = h("section", { "aria-labelledby": "jobs-h" }, h("h2", { id: "jobs-h" }, "My experiments"));
  const jobsList = h("div", {}, h("p", {}, "Loading…"));
  jobsBox.append(jobsList);
  const bookBox = h("section", { "aria-labelledby": "book-h" }, h("h2", { id: "book-h" }, "Rig time"));
  const bookList = h("div", {}, h("p", {}, "Loading…"));
  const bookStatus = statusBox();
  bookBox.append(bookList, bookStatus);
  const asgBox = h("section", { "aria-labelledby": "asg-h" }, h("h2", { id: "asg-h" }, "My assignments"));
  const asgList = h("div", {}, h("p", {}, "Loading…"));
  asgBox.append(asgList);

  root.append(
    h("h1", {}, `Hello, ${ctx.me.name}`),
    h("p", {}, h("a", { class: "button", href: "#/new" }, "Design and run a new experiment")),
    h("div", { class: "grid" }, jobsBox, bookBox, asgBox),
  );

  // The list comes a page at a time (docs/api.md "Pages"): the newest page, and as
  // many older ones as the user asked for, all refreshed together so that a job
  // that moves down a page is never lost between them.
  let timer = 0;
  let pages = 1;
  const more = h("button", { type: "button", class: "secondary small", hidden: true }, "Show older experiments");
  more.addEventListener("click", () => {
    pages += 1;
    void refreshJobs(true);
  });
  const refreshJobs = async (force = false) => {
    if (left) return;
    try {
      const jobs: Job[] = [];
      let next: number | null = null;
      for (let i = 0; i < pages; i++) {
        const p: Page<Job> = await apiPage<Job>("/api/jobs?limit=50", next);
        jobs.push(...p.items);
        next = p.next;
        if (next === null) break;
      }
      // Never rebuild the table under a keyboard user's focus.
      if (!force && jobsList.contains(document.activeElement)) {
        clearTimeout(timer);
        timer = window.setTimeout(() => void refreshJobs(), 2000);
        return;
      }
      more.hidden = next === null;
      jobsList.replaceChildren(
        jobs.length
          ? table(["Job", "Submitted", "Target", "Configuration", "Status", "Queue position", ""], jobs.map(jobRow))
          : h("p", {}, "No experiments yet."),
        more,
      );
      const active = jobs.some((j) => j.status === "queued" || j.status === "running");
      clearTimeout(timer);
      timer = window.setTimeout(() => void refreshJobs(), active ? 2000 : 10000);
    } catch (e) {
      showError(jobsList, e);
    }
  };
  let left = false;
  ctx.onLeave(() => {
    left = true;
    clearTimeout(timer);
  });

  const refreshSlots = async () => {
    try {
      const rigs = await loadRigs();
      const slots = await loadSlots(rigs);
      const mine = (s: Slot) => s.booked_by === ctx.me.name;
      const act = (s: Slot) => {
        if (mine(s))
          return h("button", { type: "button", class: "small", onclick: () => void book(s, false) }, "Cancel booking");
        if (!s.booked_by && ctx.me.role === "student")
          return h("button", { type: "button", class: "small", onclick: () => void book(s, true) }, "Book");
        return s.booked_by ? `booked by ${s.booked_by}` : "free";
      };
      bookList.replaceChildren(
        slots.length
          ? table(
              ["Rig", "From", "To", "For", "Booking"],
              slots.map((s) => [s.rig, fmtTime(s.start), fmtTime(s.end), s.student ?? (s.course_id ? `course ${s.course_id}` : "—"), act(s)]),
              "Your bookings and the slots you may book",
            )
          : h("p", {}, "No rig time is scheduled for you. Virtual experiments never wait for a rig."),
      );
    } catch (e) {
      showError(bookList, e);
    }
  };
  const book = async (s: Slot, on: boolean) => {
    try {
      await api(on ? "POST" : "DELETE", `/api/slots/${s.id}/book`);
      bookStatus.className = "status ok";
      bookStatus.textContent = on ? `Booked ${s.rig} from ${fmtTime(s.start)}.` : "Booking cancelled.";
      await refreshSlots();
    } catch (e) {
      showError(bookStatus, e);
    }
  };

  const refreshAssignments = async () => {
    try {
      const as = await loadAssignments();
      const student = ctx.me.role === "student";
      const grades = student
        ? (await api<{ rows: StudentGrade[] }>("GET", `/api/students/${encodeURIComponent(ctx.me.name)}/grades`)).rows
        : [];
      const gradeOf = (id: number) => grades.find((g) => g.assignment_id === id);
      asgList.replaceChildren(
        as.length
          ? table(
              ["Assignment", "Deadline", student ? "Attempts" : "Attempts allowed", student ? "Grade" : "", ""],
              as.map((a) => {
                const g = gradeOf(a.id);
                const limit = a.spec.max_attempts ?? "∞";
                return [
                  assignmentName(a),
                  fmtTime(a.spec.deadline ?? null),
                  student ? `${g?.attempts ?? 0} of ${limit}` : String(limit),
                  student ? (g?.total === null || g?.total === undefined ? "—" : `${fmt(g.total, 1)} / 100`) : "",
                  student
                    ? h(
                        "span",
                        { class: "actions" },
                        h("a", { href: `#/new?assignment=${a.id}` }, "Attempt"),
                        g?.job_id ? [" ", h("a", { href: `#/jobs/${g.job_id}` }, "Graded run")] : null,
                      )
                    : h("a", { href: `#/gradebook?assignment=${a.id}` }, "Gradebook"),
                ];
              }),
            )
          : h("p", {}, "No assignments."),
      );
    } catch (e) {
      showError(asgList, e);
    }
  };

  await Promise.all([refreshJobs(), refreshSlots(), refreshAssignments()]);
}
