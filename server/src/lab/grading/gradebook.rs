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

/// A gradebook policy name that is neither `best` nor `last`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown gradebook policy `{0}` (best, last)")]
pub struct UnknownPolicy(pub String);

impl std::str::FromStr for Policy {
    type Err = UnknownPolicy;
    fn from_str(s: &str) -> Result<Self, UnknownPolicy> {
        match s {
            "best" => Ok(Policy::Best),
            "last" => Ok(Policy::Last),
            _ => Err(UnknownPolicy(s.to_string())),
        }
    }
}

/// A student's attempts at an assignment as the gradebook sees them: how many,
/// and the one that counts under the policy (the store chooses it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, sqlx::FromRow)]
pub struct Tally {
    pub student_id: i64,
    pub attempts: i64,
    /// The attempt that counts; `None` while none is graded.
    pub number: Option<i64>,
    pub job_id: Option<i64>,
    /// Its current total (%).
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

/// The gradebook of `students` (id, name), every one listed, ranked by total
/// (highest first; the ungraded last, by name).
pub fn build(students: &[(i64, String)], tallies: &[Tally]) -> Vec<Row> {
    let by_student: std::collections::HashMap<i64, &Tally> =
        tallies.iter().map(|t| (t.student_id, t)).collect();
    let mut rows: Vec<Row> = students
        .iter()
        .map(|(id, name)| {
            let t = by_student.get(id).copied();
            let counted = t.filter(|t| t.total.is_some());
            Row {
                rank: None,
                student_id: *id,
                student: name.clone(),
                total: counted.and_then(|c| c.total),
                attempt: counted.and_then(|c| c.number),
                attempts: t.map_or(0, |t| usize::try_from(t.attempts).unwrap_or(0)),
                job_id: counted.and_then(|c| c.job_id),
                version: counted.and_then(|c| c.version),
                graded_at: counted.and_then(|c| c.graded_at.clone()),
                recording: counted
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
pub fn to_csv(rows: &[Row]) -> Result<String, csv::Error> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record([
        "rank",
        "student",
        "total",
        "attempt",
        "attempts",
        "job_id",
        "version",
        "graded_at",
    ])?;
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
        ])?;
    }
    let bytes = w
        .into_inner()
        .map_err(|e| csv::Error::from(e.into_error()))?;
    String::from_utf8(bytes)
        .map_err(|e| csv::Error::from(std::io::Error::new(std::io::ErrorKind::InvalidData, e)))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t(student_id: i64, attempts: i64, counting: Option<(i64, f64)>) -> Tally {
        Tally {
            student_id,
            attempts,
            number: counting.map(|c| c.0),
            job_id: counting.map(|c| student_id * 100 + c.0),
            total: counting.map(|c| c.1),
            version: counting.map(|_| 1),
            graded_at: None,
        }
    }

    #[test]
    fn ranks_with_ties_and_the_ungraded_last() {
        let students = vec![
            (1, "ann".to_string()),
            (2, "ben".into()),
            (3, "cy".into()),
            (4, "dee".into()),
            (5, "eve".into()),
        ];
        // eve tried once and was not graded; dee never tried.
        let tallies = vec![
            t(3, 2, Some((1, 60.0))),
            t(1, 2, Some((1, 90.0))),
            t(2, 1, Some((1, 60.0))),
            t(5, 1, None),
        ];
        let rows = build(&students, &tallies);
        let names: Vec<&str> = rows.iter().map(|r| r.student.as_str()).collect();
        assert_eq!(names, ["ann", "ben", "cy", "dee", "eve"]);
        assert_eq!(
            rows.iter().map(|r| r.rank).collect::<Vec<_>>(),
            [Some(1), Some(2), Some(2), None, None]
        );
        assert_eq!(
            (rows[0].total, rows[0].attempt, rows[0].attempts),
            (Some(90.0), Some(1), 2)
        );
        assert_eq!(
            rows[0].recording.as_deref(),
            Some("/api/jobs/101/recording.csv")
        );
        assert_eq!((rows[4].attempts, rows[4].attempt), (1, None));
        let csv = to_csv(&rows).unwrap();
        assert_eq!(
            csv.lines().next().unwrap(),
            "rank,student,total,attempt,attempts,job_id,version,graded_at"
        );
        assert_eq!(csv.lines().nth(1).unwrap(), "1,ann,90.00,1,2,101,1,");
        assert_eq!(csv.lines().nth(4).unwrap(), ",dee,,,0,,,");
        assert_eq!(csv.lines().nth(5).unwrap(), ",eve,,,1,,,");
    }
}
