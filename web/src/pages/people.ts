// Students and courses: create courses, add students one by one or from a
// CSV roster (header name,password).

import { allPages, api, type Course, type CourseItem, type RosterResult, type User } from "../api";
import type { Ctx } from "../main";
import { field, h, select, showError, showOk, statusBox, table, handler } from "../ui";

export async function peoplePage(root: HTMLElement, ctx: Ctx): Promise<void> {
  const status = statusBox();
  const coursesBox = h("div", {});
  const usersBox = h("div", {});
  let courses: CourseItem[] = [];

  const courseSel = select("course", []);
  const rosterCourse = select("roster-course", []);
  const refresh = async () => {
    try {
      courses = await allPages<CourseItem>("/api/courses");
      coursesBox.replaceChildren(
        courses.length
          ? table(
              ["Course", "Instructor", "Students"],
              courses.map((c) => [c.name, c.instructor.name, c.member_count ? String(c.member_count) : "none yet"]),
            )
          : h("p", {}, "No courses yet."),
      );
      for (const s of [courseSel, rosterCourse]) {
        const keep = s.value;
        s.replaceChildren(h("option", { value: "" }, "— none —"), ...courses.map((c) => h("option", { value: String(c.id) }, c.name)));
        if (keep) s.value = keep;
        else if (courses.length) s.value = String(courses[courses.length - 1].id);
      }
      const users = await allPages<User>("/api/users");
      usersBox.replaceChildren(table(["Name", "Role"], users.map((u) => [u.name, u.role])));
    } catch (e) {
      showError(status, e);
    }
  };

  // New course.
  const cname = h("input", { name: "course-name", required: true });
  const courseForm = h("form", { class: "card" }, h("h2", {}, "New course"), field("Course name", cname), h("button", { type: "submit" }, "Create course"));
  courseForm.addEventListener("submit", handler(async (e) => {
    e.preventDefault();
    try {
      const c = await api<Course>("POST", "/api/courses", { name: cname.value.trim() });
      cname.value = "";
      await refresh();
      courseSel.value = rosterCourse.value = String(c.id);
      showOk(status, `Course "${c.name}" created.`);
    } catch (err) {
      showError(status, err);
    }
  }));

  // New student, optionally enrolled in a course.
  const sname = h("input", { name: "student-name", required: true, autocomplete: "off", pattern: "[A-Za-z0-9._-]{1,64}" });
  const spass = h("input", { name: "student-password", type: "password", required: true, minlength: "8", autocomplete: "new-password" });
  const roleSel = select("role", ctx.me.role === "admin" ? [["student", "Student"], ["instructor", "Instructor"], ["admin", "Admin"]] : [["student", "Student"]]);
  const studentForm = h(
    "form",
    { class: "card" },
    h("h2", {}, "Add a student"),
    field("Name", sname, "Letters, digits, dot, dash, underscore."),
    field("Password", spass, "At least 8 characters."),
    field("Role", roleSel),
    field("Enrol in course", courseSel),
    h("button", { type: "submit" }, "Add"),
  );
  studentForm.addEventListener("submit", handler(async (e) => {
    e.preventDefault();
    try {
      const u = await api<User>("POST", "/api/users", { name: sname.value.trim(), password: spass.value, role: roleSel.value });
      if (courseSel.value) await api("POST", `/api/courses/${courseSel.value}/members`, { user: u.name });
      const enrolled = courseSel.value !== "";
      sname.value = spass.value = "";
      await refresh();
      showOk(status, `${u.name} added${enrolled ? " and enrolled" : ""}.`);
    } catch (err) {
      showError(status, err);
    }
  }));

  // Roster import: a CSV file or pasted text.
  const rosterText = h("textarea", { name: "roster", rows: "5", placeholder: "name,password\nbob,a-long-password\n…" });
  const rosterFile = h("input", { type: "file", accept: ".csv,text/csv", name: "roster-file" });
  rosterFile.addEventListener("change", handler(async () => {
    const f = rosterFile.files?.[0];
    if (f) rosterText.value = await f.text();
  }));
  const rosterForm = h(
    "form",
    { class: "card" },
    h("h2", {}, "Import a roster"),
    field("Course", rosterCourse),
    field("CSV file", rosterFile),
    field("…or paste the CSV (header name,password)", rosterText),
    h("button", { type: "submit" }, "Import"),
  );
  rosterForm.addEventListener("submit", handler(async (e) => {
    e.preventDefault();
    try {
      if (!rosterCourse.value) throw new Error("Choose the course the roster is for.");
      const res = await api<RosterResult>("POST", `/api/courses/${rosterCourse.value}/roster`, undefined, {
        text: rosterText.value,
        contentType: "text/csv",
      });
      await refresh();
      showOk(status, `Roster imported: ${res.created.length} new students, ${res.enrolled.length} enrolled.`);
    } catch (err) {
      showError(status, err);
    }
  }));

  root.append(
    h("h1", {}, "Students and courses"),
    status,
    h("section", {}, h("h2", {}, "Courses"), coursesBox),
    h("div", { class: "grid" }, courseForm, studentForm, rosterForm),
    h("section", {}, h("h2", {}, "People"), usersBox),
  );
  await refresh();
}
