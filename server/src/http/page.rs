//! Cursor pagination (docs/api.md, "Pages"): `?after=ID&limit=N` on every list
//! that grows. A page is the rows after the cursor in the list's own order; the
//! answer keeps its shape (an array stays an array) and says where the next page
//! starts in two headers, `Link: <...>; rel="next"` (RFC 8288) and
//! `X-Next-After: ID`, present only when there is a next page. A cursor is a row
//! id, so a page never repeats or skips a row when rows are added meanwhile.

use crate::lab::error::{ApiError, ApiResult};
use axum::http::{HeaderName, HeaderValue};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::Serialize;

/// The header naming the next page's cursor.
pub const NEXT_AFTER: &str = "x-next-after";

/// A requested page.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Page {
    /// The cursor: the id of the last row of the previous page.
    pub after: Option<i64>,
    /// Rows on this page.
    pub limit: i64,
}

impl Page {
    /// From the query's `after` and `limit` (text as given), with the list's default
    /// and largest page size.
    pub fn parse(
        after: Option<&str>,
        limit: Option<&str>,
        default: i64,
        max: i64,
    ) -> ApiResult<Self> {
        let after = after
            .map(|s| {
                s.parse::<i64>().ok().filter(|&v| v >= 0).ok_or_else(|| {
                    ApiError::validation("after", "must be a row id (an integer >= 0)")
                })
            })
            .transpose()?;
        let limit = match limit {
            None => default,
            Some(s) => s
                .parse::<i64>()
                .ok()
                .filter(|v| (1..=max).contains(v))
                .ok_or_else(|| ApiError::validation("limit", format!("must be 1 to {max}")))?,
        };
        Ok(Self { after, limit })
    }

    /// Rows to fetch: one more than the page, to know whether a next page exists.
    pub fn fetch(&self) -> i64 {
        self.limit + 1
    }

    /// Trim the fetched rows to the page; the cursor of the next page, if any.
    pub fn cut<T>(&self, rows: &mut Vec<T>, id: impl Fn(&T) -> i64) -> Option<i64> {
        let limit = usize::try_from(self.limit).unwrap_or(usize::MAX);
        if rows.len() > limit {
            rows.truncate(limit);
            rows.last().map(id)
        } else {
            None
        }
    }

    /// A JSON answer with the next page's headers. `path` is the list's path and
    /// `query` its other parameters (`k=v&...`, already encoded, or empty).
    pub fn respond<T: Serialize>(
        &self,
        body: T,
        next: Option<i64>,
        path: &str,
        query: &str,
    ) -> Response {
        let mut resp = Json(body).into_response();
        if let Some(next) = next {
            let sep = if query.is_empty() { "" } else { "&" };
            let link = format!(
                "<{path}?{query}{sep}after={next}&limit={}>; rel=\"next\"",
                self.limit
            );
            let h = resp.headers_mut();
            if let Ok(v) = HeaderValue::from_str(&link) {
                h.insert(axum::http::header::LINK, v);
            }
            h.insert(HeaderName::from_static(NEXT_AFTER), HeaderValue::from(next));
        }
        resp
    }
}

/// `k=v` pairs, percent-encoded, joined by `&` (for the next page's link).
pub fn query_string<'a>(pairs: impl IntoIterator<Item = (&'a str, Option<&'a str>)>) -> String {
    pairs
        .into_iter()
        .filter_map(|(k, v)| v.map(|v| format!("{k}={}", encode(v))))
        .collect::<Vec<_>>()
        .join("&")
}

fn encode(s: &str) -> String {
    s.bytes()
        .map(|b| match b {
            b'A'..=b'Z' | b'a'..=b'z' | b'0'..=b'9' | b'-' | b'_' | b'.' | b'~' => {
                (b as char).to_string()
            }
            _ => format!("%{b:02X}"),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounds_are_checked_and_named() {
        assert_eq!(
            Page::parse(None, None, 50, 500).unwrap(),
            Page {
                after: None,
                limit: 50
            }
        );
        assert_eq!(
            Page::parse(Some("7"), Some("500"), 50, 500).unwrap(),
            Page {
                after: Some(7),
                limit: 500
            }
        );
        for (a, l, field) in [
            (Some("x"), None, "after"),
            (Some("-1"), None, "after"),
            (None, Some("0"), "limit"),
            (None, Some("501"), "limit"),
            (None, Some("ten"), "limit"),
        ] {
            let e = Page::parse(a, l, 50, 500).unwrap_err();
            assert_eq!(e.field.as_deref(), Some(field));
        }
    }

    #[test]
    fn cut_keeps_the_page_and_names_the_next_cursor() {
        let p = Page {
            after: None,
            limit: 2,
        };
        let mut rows = vec![9, 8, 7];
        assert_eq!(p.cut(&mut rows, |r| *r), Some(8));
        assert_eq!(rows, [9, 8]);
        let mut rows = vec![9, 8];
        assert_eq!(p.cut(&mut rows, |r| *r), None);
    }
}
