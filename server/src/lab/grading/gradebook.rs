//! The gradebook: for each student the attempt that counts (the best or the last
//! graded one, as the instructor chooses), ranked, and its CSV export for an LMS.

use serde::{Deserialize, Serialize};

/// Which attempt counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Policy {
    /// The highest total (the earlier attempt on a tie).
    #[default]
    Best,
    /// The most recent graded attempt.
    Last,
}

impl Policy {
    pub fn as_str(self) -> &'static str {
        match self {
            Policy::Best => "best",
            Policy::Last => "last",
        }
    }
}

impl std::str::FromStr for Policy {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "best" => Ok(Policy::Best),
            "last" => Ok(Policy::Last),
            _ => Err(format!("unknown gradebook policy `{s}` (best, last)")),
        }
    }
}

/// One graded attempt, as the gradebook sees it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, sqlx::FromRow)]
pub struct GradedAttempt {
    pub student_id: i64,
    pub number: i64,
    pub job_id: Option<i64>,
    /// Current total (%); `None` if the run could not be graded.
    pub total: Option<f64>,
    pub version: Option<i64>,
    pub graded_at: Option<String>,
}

/// A gradebook row: a student and the attempt that counts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// 1 for the best; equal totals share a rank (1, 2, 2, 4); `None` without a grade.
    pub rank: Option<usize>,
    pub student_id: i64,
    pub student: String,
    pub total: Option<f64>,
    /// The attempt that counts (its number), and how many the student made.
    pub attempt: Option<i64>,
    pub attempts: usize,
    pub job_id: Option<i64>,
    pub version: Option<i64>,
    pub graded_at: Option<String>,
    /// The recording of the attempt that counts.
    pub recording: Option<String>,
}

/// The attempt that counts among one student's attempts.
pub fn counting(attempts: &[&GradedAttempt], policy: Policy) -> Option<GradedAttempt> {
    let graded = attempts.iter().filter(|a| a.total.is_some());
    match policy {
        Policy::Best => graded
            .max_by(|a, b| {
                let (x, y) = (a.total.unwrap_or(0.0), b.total.unwrap_or(0.0));
                x.total_cmp(&y).then(b.number.cmp(&a.number))
            })
            .map(|a| (*a).clone()),
        Policy::Last => graded.max_by_key(|a| a.number).map(|a| (*a).clone()),
    }
}

/// The gradebook of `students` (id, name), every one listed, ranked by total
/// (highest first; the ungraded last, by name).
pub fn build(students: &[(i64, String)], attempts: &[GradedAttempt], policy: Policy) -> Vec<Row> {
    // Grouped once: O(students + attempts), not a scan of the attempts per student.
    let mut by_student: std::collections::HashMap<i64, Vec<&GradedAttempt>> =
        std::collections::HashMap::with_capacity(students.len());
    for a in attempts {
        by_student.entry(a.student_id).or_default().push(a);
    }
    let mut rows: Vec<Row> = students
        .iter()
        .map(|(id, name)| {
            let mine = by_student.remove(id).unwrap_or_default();
            let c = counting(&mine, policy);
            Row {
                rank: None,
                student_id: *id,
                student: name.clone(),
                total: c.as_ref().and_then(|c| c.total),
                attempt: c.as_ref().map(|c| c.number),
                attempts: mine.len(),
                job_id: c.as_ref().and_then(|c| c.job_id),
                version: c.as_ref().and_then(|c| c.version),
                graded_at: c.as_ref().and_then(|c| c.graded_at.clone()),
                recording: c
                    .as_ref()
                    .and_then(|c| c.job_id)
                    .map(|j| format!("/api/jobs/{j}/recording.csv")),
            }
        })
        .collect();
    rows.sort_by(|a, b| match (a.total, b.total) {
        (Some(x), Some(y)) => y.total_cmp(&x).then_with(|| a.student.cmp(&b.student)),
        (Some(_), None) => std::cmp::Ordering::Less,
        (None, Some(_)) => std::cmp::Ordering::Greater,
        (None, None) => a.student.cmp(&b.student),
    });
    let mut prev: Option<(f64, usize)> = None;
    for (i, r) in rows.iter_mut().enumerate() {
        if let Some(t) = r.total {
            let rank = match prev {
                Some((pt, pr)) if pt == t => pr,
                _ => i + 1,
            };
            r.rank = Some(rank);
            prev = Some((t, rank));
        }
    }
    rows
}

/// The gradebook as CSV: `rank,student,total,attempt,attempts,job_id,version,graded_at`.
pub fn to_csv(rows: &[Row]) -> Result<String, String> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let e = |e: csv::Error| e.to_string();
    w.write_record([
        "rank",
        "student",
        "total",
        "attempt",
        "attempts",
        "job_id",
        "version",
        "graded_at",
    ])
    .map_err(e)?;
    let o = |v: Option<i64>| v.map_or(String::new(), |v| v.to_string());
    for r in rows {
        w.write_record([
            r.rank.map_or(String::new(), |v| v.to_string()),
            r.student.clone(),
            r.total.map_or(String::new(), |t| format!("{t:.2}")),
            o(r.attempt),
            r.attempts.to_string(),
            o(r.job_id),
            o(r.version),
            r.graded_at.clone().unwrap_or_default(),
        ])
        .map_err(e)?;
    }
    let bytes = w.into_inner().map_err(|e| e.to_string())?;
    String::from_utf8(bytes).map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn a(student_id: i64, number: i64, total: Option<f64>) -> GradedAttempt {
        GradedAttempt {
            student_id,
            number,
            job_id: Some(student_id * 100 + number),
            total,
            version: Some(1),
            graded_at: None,
        }
    }

    #[test]
    fn best_or_last_and_ranks() {
        let students = vec![
            (1, "ann".to_string()),
            (2, "ben".into()),
            (3, "cy".into()),
            (4, "dee".into()),
        ];
        let att = vec![
            a(1, 1, Some(90.0)),
            a(1, 2, Some(40.0)),
            a(2, 1, Some(60.0)),
            a(3, 1, Some(60.0)),
            a(3, 2, None),
        ];
        let best = build(&students, &att, Policy::Best);
        let names: Vec<&str> = best.iter().map(|r| r.student.as_str()).collect();
        assert_eq!(names, ["ann", "ben", "cy", "dee"]);
        assert_eq!(
            best.iter().map(|r| r.rank).collect::<Vec<_>>(),
            [Some(1), Some(2), Some(2), None]
        );
        assert_eq!(
            (best[0].total, best[0].attempt, best[0].attempts),
            (Some(90.0), Some(1), 2)
        );
        let last = build(&students, &att, Policy::Last);
        assert_eq!(last[2].student, "ann");
        assert_eq!((last[2].total, last[2].attempt), (Some(40.0), Some(2)));
        // cy's last attempt could not be graded: the last graded one counts.
        assert_eq!(
            last.iter().find(|r| r.student == "cy").unwrap().attempt,
            Some(1)
        );
        let csv = to_csv(&best).unwrap();
        assert_eq!(
            csv.lines().next().unwrap(),
            "rank,student,total,attempt,attempts,job_id,version,graded_at"
        );
        assert_eq!(csv.lines().nth(1).unwrap(), "1,ann,90.00,1,2,101,1,");
        assert_eq!(csv.lines().nth(4).unwrap(), ",dee,,,0,,,");
    }
}
