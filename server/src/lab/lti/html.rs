//! The few HTML pages LTI needs before the web UI can take over: a refused launch's
//! error page, the auto-submitting form that posts a message to the LMS, the
//! deep-linking picker and the configuration page. Every value is escaped.

/// Escape text for HTML content and attribute values.
pub fn esc(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// A whole page around `body` (already HTML).
pub fn page(title: &str, body: &str) -> String {
    format!(
        r#"<!doctype html>
<html lang="en"><head><meta charset="utf-8"><meta name="referrer" content="no-referrer">
<title>{t} — Cart-pendulum lab</title></head>
<body style="font-family: sans-serif; max-width: 44em; margin: 2em auto; line-height: 1.4">
{body}
</body></html>"#,
        t = esc(title)
    )
}

/// The page of a refused launch: what failed (the claim or parameter) and why,
/// and what the user can do.
pub fn error_page(field: Option<&str>, reason: &str) -> String {
    let what = field
        .map(|f| {
            format!(
                "<p>At fault: <code id=\"lti-error-field\">{}</code></p>",
                esc(f)
            )
        })
        .unwrap_or_default();
    page(
        "Launch refused",
        &format!(
            "<h1>The lab could not open this link</h1>\n\
             <p id=\"lti-error\" role=\"alert\">{}</p>\n{what}\n\
             <p>Nothing was changed in the lab. Open the link again from your course; \
             if this persists, show this page to your course's administrator.</p>",
            esc(reason)
        ),
    )
}

/// A page that posts `fields` to `action` at once (the form_post response mode of
/// OpenID Connect, and how LTI messages go to the LMS).
pub fn autopost(action: &str, fields: &[(&str, &str)]) -> String {
    let inputs: String = fields
        .iter()
        .map(|(k, v)| {
            format!(
                "<input type=\"hidden\" name=\"{}\" value=\"{}\">",
                esc(k),
                esc(v)
            )
        })
        .collect();
    page(
        "Returning to the course",
        &format!(
            "<form id=\"lti-autopost\" method=\"post\" action=\"{}\">{inputs}\
             <noscript><button type=\"submit\">Continue</button></noscript></form>\n\
             <script>document.getElementById('lti-autopost').submit();</script>",
            esc(action)
        ),
    )
}

#[cfg(test)]
mod tests {
    #[test]
    fn escapes_markup_and_quotes() {
        assert_eq!(
            super::esc(r#"<a href="x">'&'"#),
            "&lt;a href=&quot;x&quot;&gt;&#39;&amp;&#39;"
        );
    }
}
