// The grading service's API (docs/grading.md): assignments per course,
// versioned; attempts; grades; the gradebook.

import { allPages, api, type CourseItem, type Metrics, type UserRef } from "./api";

export interface Criterion {
  metric: string;
  weight?: number;
  at_most?: number;
  at_least?: number;
  equals?: boolean;
  full?: number;
  zero?: number;
}

/** The assignment as instructors write it (TOML or JSON). */
export interface AssignmentSpec {
  title: string;
  description?: string;
  configuration: string;
  reference?: Record<string, unknown>;
  disturbance?: { kind: string; at: number; duration_s: number; force_n?: number; torque_nm?: number } | null;
  duration_s: number;
  runs_on?: "virtual" | "rig" | "virtual_then_rig";
  deadline?: string | null;
  max_attempts?: number | null;
  metrics?: Record<string, unknown>;
  supervisor?: Record<string, unknown>;
  criteria: Criterion[];
}

export type Policy = "best" | "last";

/** `GET /api/assignments/{id}`. */
export interface Assignment {
  id: number;
  course_id: number;
  version: number;
  gradebook: Policy;
  created_at: string;
  spec: AssignmentSpec;
  versions: { version: number; created_at: string; created_by: string }[];
  links: { attempts: string; gradebook: string; gradebook_csv: string };
}

/** One criterion's outcome: `points` is its share of the total (percent). */
export interface CriterionScore {
  metric: string;
  value: number | null;
  /** In [0, 1]. */
  score: number;
  weight: number;
  points: number;
  /** The rule in words, and why a value is missing. */
  note: string;
}

/** One grading of an attempt (a new one each time the criteria change). */
export interface GradeRecord {
  id: number;
  /** The assignment version whose criteria graded it. */
  version: number;
  total: number | null;
  metrics: Metrics | null;
  score: { criteria: CriterionScore[]; total: number } | null;
  error: string | null;
  note: string | null;
  graded_at: string;
}

/** `GET /api/assignments/{id}/attempts` (and `POST`, with `job`). */
export interface Attempt {
  id: number;
  assignment_id: number;
  number: number;
  student: UserRef;
  job_id: number | null;
  job_status: string | null;
  submitted_at: string;
  grade: GradeRecord | null;
  history: GradeRecord[];
}

/** One row of `GET /api/students/{name}/grades` (`{student, rows}`). */
export interface StudentGrade {
  course_id: number;
  assignment_id: number;
  title: string;
  gradebook: Policy;
  attempts: number;
  total: number | null;
  attempt: number | null;
  job_id: number | null;
  version: number | null;
  graded_at: string | null;
}

/** One row of `GET /api/assignments/{id}/gradebook` (`{assignment_id, title, version, gradebook, rows}`). */
export interface GradebookRow {
  /** 1 for the best; equal totals share a rank; null without a grade. */
  rank: number | null;
  student_id: number;
  student: string;
  total: number | null;
  attempt: number | null;
  attempts: number;
  job_id: number | null;
  version: number | null;
  graded_at: string | null;
  recording: string | null;
  /** The score's passback to the LMS, when the assignment is a link in one (docs/lti.md). */
  passback?: Passback | null;
}

/** Where a score is on its way to the LMS gradebook (AGS). */
export interface Passback {
  /** `pending` (queued or retrying), `sent`, or `failed` (the LMS refused it). */
  state: "pending" | "sent" | "failed";
  score: number;
  tries: number;
  last_error: string | null;
  next_try_at: string | null;
  sent_at: string | null;
}

/** The passback state in words, for the gradebook's LMS column. */
export function passbackText(p: Passback | null | undefined): string {
  if (!p) return "—";
  if (p.state === "sent") return `sent ${p.score.toFixed(1)}`;
  if (p.state === "failed") return `refused: ${p.last_error ?? "by the LMS"}`;
  return p.tries > 0 ? `retrying (${p.tries} tries; ${p.last_error ?? ""})` : "queued";
}

export function assignmentName(a: Assignment): string {
  return a.spec.title || `Assignment ${a.id}`;
}

/** Every assignment of every course the caller sees. */
export async function loadAssignments(): Promise<Assignment[]> {
  const courses = await allPages<CourseItem>("/api/courses");
  const per = await Promise.all(courses.map((c) => api<Assignment[]>("GET", `/api/courses/${c.id}/assignments`)));
  return per.flat();
}

/** The attempt that ran this job, if it was one (searching the caller's assignments). */
export async function attemptOfJob(jobId: number): Promise<{ assignment: Assignment; attempt: Attempt } | null> {
  for (const a of await loadAssignments()) {
    // The attempt that ran this job only, not the assignment's whole list.
    const atts = await api<Attempt[]>("GET", `/api/assignments/${a.id}/attempts?job_id=${jobId}`);
    const att = atts.find((t) => t.job_id === jobId);
    if (att) return { assignment: a, attempt: att };
  }
  return null;
}
