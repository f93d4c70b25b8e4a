// The grading service's API (docs/grading.md): assignments per course,
// versioned; attempts; grades; the gradebook.

import { allPages, api, isMissing, list } from "./api";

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

export interface Assignment {
  id: number;
  course_id: number;
  version: number;
  gradebook: "best" | "last";
  created_at?: string;
  spec: AssignmentSpec;
  versions?: { version: number; created_at: string; created_by?: unknown }[];
}

export interface GradeRecord {
  id?: number;
  version?: number;
  total?: number | null;
  metrics?: Record<string, number | boolean | string | null> | null;
  score?: { total?: number; criteria?: { metric: string; value?: number | null; score?: number; weight?: number; points?: number; note?: string }[] } | null;
  error?: string | null;
  note?: string | null;
  graded_at?: string;
}

export interface Attempt {
  id: number;
  number: number;
  student: { id: number; name: string };
  job_id: number | null;
  job_status?: string;
  submitted_at?: string;
  grade?: GradeRecord | null;
  history?: GradeRecord[];
}

export interface StudentGrade {
  course_id: number;
  assignment_id: number;
  title: string;
  attempts: number;
  total: number | null;
  attempt: number | null;
  job_id: number | null;
}

export function assignmentName(a: Assignment): string {
  return a.spec?.title ?? `Assignment ${a.id}`;
}

/** Every assignment of every course the caller sees; `null` when the server has no grading API. */
export async function loadAssignments(): Promise<Assignment[] | null> {
  const courses = await allPages<{ id: number }>("/api/courses");
  try {
    const per = await Promise.all(courses.map((c) => api("GET", `/api/courses/${c.id}/assignments`).then((v) => list<Assignment>(v))));
    return per.flat();
  } catch (e) {
    if (isMissing(e)) return null;
    throw e;
  }
}

/** The attempt that ran this job, if it was one (searching the caller's assignments). */
export async function attemptOfJob(jobId: number): Promise<{ assignment: Assignment; attempt: Attempt } | null> {
  const as = await loadAssignments();
  if (!as) return null;
  for (const a of as) {
    // The attempt that ran this job only, not the assignment's whole list.
    const atts = list<Attempt>(await api("GET", `/api/assignments/${a.id}/attempts?job_id=${jobId}`).catch(() => []));
    const att = atts.find((t) => t.job_id === jobId);
    if (att) return { assignment: a, attempt: att };
  }
  return null;
}
