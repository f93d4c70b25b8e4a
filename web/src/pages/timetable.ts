// The rig timetable: slots per rig (create, move, delete) and who booked them.

import { allPages, api, type CourseItem, type Slot } from "../api";
import type { Ctx } from "../main";
import { field, fmtTime, fromLocalInput, h, select, showError, showOk, statusBox, table, toLocalInput, handler } from "../ui";
import { loadRigs } from "./dashboard";

export async function timetablePage(root: HTMLElement, _ctx: Ctx): Promise<void> {
  const rigs = await loadRigs();
  const courses = await allPages<CourseItem>("/api/courses");
  if (rigs.length === 0) {
    root.append(h("h1", {}, "Rig timetable"), h("p", {}, "No rigs are configured."));
    return;
  }
  const rigSel = select("rig", rigs.map((r) => [r.name, r.name]));
  const listBox = h("div", {});
  const status = statusBox();

  // Default: the next full hour, for one hour.
  const start0 = new Date();
  start0.setMinutes(0, 0, 0);
  start0.setHours(start0.getHours() + 1);
  const start = h("input", { type: "datetime-local", name: "start", required: true, value: toLocalInput(start0.toISOString()) });
  const end = h("input", { type: "datetime-local", name: "end", required: true, value: toLocalInput(new Date(start0.getTime() + 3600e3).toISOString()) });
  const forKind = select("for", [["course", "A course"], ["student", "One student"]], courses.length ? "course" : "student");
  const course = select("course", courses.map((c) => [String(c.id), c.name]));
  const student = h("input", { name: "student", autocomplete: "off" });
  const fCourse = field("Course", course);
  const fStudent = field("Student's name", student);
  const showFor = () => {
    fCourse.hidden = forKind.value !== "course";
    fStudent.hidden = forKind.value !== "student";
  };
  forKind.addEventListener("change", showFor);
  showFor();

  const refresh = async () => {
    try {
      const slots = await api<Slot[]>("GET", `/api/rigs/${encodeURIComponent(rigSel.value)}/slots`);
      const courseName = (id: number | null) => courses.find((c) => c.id === id)?.name ?? (id ? `course ${id}` : "—");
      listBox.replaceChildren(
        slots.length
          ? table(
              ["From", "To", "For", "Booked by", ""],
              slots.map((s) => [fmtTime(s.start), fmtTime(s.end), s.student ? `student ${s.student}` : courseName(s.course_id ?? null), s.booked_by ?? "free", slotActions(s)]),
              `Slots on ${rigSel.value}`,
            )
          : h("p", {}, `No upcoming slots on ${rigSel.value}.`),
      );
    } catch (e) {
      showError(listBox, e);
    }
  };

  const slotActions = (s: Slot): HTMLElement => {
    const ns = h("input", { type: "datetime-local", value: toLocalInput(s.start), "aria-label": `New start of the slot from ${fmtTime(s.start)}` });
    const ne = h("input", { type: "datetime-local", value: toLocalInput(s.end), "aria-label": `New end of the slot from ${fmtTime(s.start)}` });
    const move = h("button", { type: "button", class: "small" }, "Move");
    const del = h("button", { type: "button", class: "small danger" }, "Delete");
    const box = h("details", { class: "slot-edit" }, h("summary", {}, "Move or delete"), h("div", { class: "row2" }, ns, ne), h("div", { class: "buttons" }, move, del));
    move.addEventListener("click", () => void moveSlot(s, fromLocalInput(ns.value), fromLocalInput(ne.value)));
    del.addEventListener("click", handler(async () => {
      if (s.booked_by && !confirm(`${s.booked_by} has booked this slot. Delete it anyway?`)) return;
      try {
        await api("DELETE", `/api/slots/${s.id}`);
        await refresh();
        showOk(status, "Slot deleted.");
      } catch (e) {
        showError(status, e);
      }
    }));
    return box;
  };

  // Moved in place: the slot keeps its course or student and its booking.
  const moveSlot = async (s: Slot, ns: string, ne: string) => {
    try {
      await api("PATCH", `/api/slots/${s.id}`, { start: ns, end: ne });
      await refresh();
      showOk(status, `Slot moved to ${fmtTime(ns)} – ${fmtTime(ne)}.`);
    } catch (e) {
      showError(status, e);
    }
  };

  const form = h(
    "form",
    { class: "card", "aria-labelledby": "new-slot-h" },
    h("h2", { id: "new-slot-h" }, "New slot"),
    h("div", { class: "row2" }, field("Starts", start), field("Ends", end)),
    h("div", { class: "row2" }, field("Bookable by", forKind), fCourse, fStudent),
    h("button", { type: "submit", id: "create-slot" }, "Create slot"),
  );
  form.addEventListener("submit", handler(async (e) => {
    e.preventDefault();
    try {
      if (!start.value || !end.value) throw new Error("Give the slot's start and end.");
      const body: Record<string, unknown> = { start: fromLocalInput(start.value), end: fromLocalInput(end.value) };
      if (forKind.value === "course") {
        if (!course.value) throw new Error("Create a course first (Students & courses), or make the slot for one student.");
        body.course_id = Number(course.value);
      } else {
        if (!student.value.trim()) throw new Error("Give the student's name.");
        body.student = student.value.trim();
      }
      await api("POST", `/api/rigs/${encodeURIComponent(rigSel.value)}/slots`, body);
      await refresh();
      showOk(status, `Slot created on ${rigSel.value}: ${fmtTime(body.start as string)} – ${fmtTime(body.end as string)}.`);
    } catch (err) {
      showError(status, err);
    }
  }));
  rigSel.addEventListener("change", () => void refresh());

  root.append(h("h1", {}, "Rig timetable"), field("Rig", rigSel), listBox, form, status);
  await refresh();
}
