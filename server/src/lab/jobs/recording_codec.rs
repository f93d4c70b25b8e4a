//! How recordings are stored: the interchange CSV's cells as integers, column by
//! column, delta-encoded, then zstd.
//!
//! A recording's columns are quantised twice over: the encoders count (the cart in
//! 0.0526 mm steps, the rod in 4096 counts per turn), the DAC in 14.6 mN steps, and
//! the CSV prints every column with a fixed number of decimals. A fixed-decimal cell
//! is an integer in disguise (`0.0012345` with 7 decimals is 12345), and from one
//! sample to the next at 2 kHz those integers change by a few counts at most, so
//! their differences are small numbers that zstd packs to a bit or two. Deflating
//! the CSV text instead costs about 14 kB per second of a 2 kHz run; this codec
//! stays under 5 kB.
//!
//! The codec is lossless on the CSV text, byte for byte: `decode(encode(csv)) ==
//! csv` for any text. Columns that are not fixed-decimal (an extra column written
//! with the shortest float form, a negative zero the integers cannot carry, ...)
//! are kept as text; a CSV this parser does not understand is kept whole. Every
//! encoding is decoded again and compared before it is returned, so a quirk of the
//! input can cost space but never change a byte.

use std::fmt;

/// First bytes of a stored blob, naming the layout (bumped if it ever changes).
const MAGIC: &[u8; 4] = b"CPR1";
/// zstd level: the payload is already small (about a byte a cell), so the slow
/// levels gain little: 19 took 2.4 s to encode 16 s of run on this (loaded)
/// machine, for 2.8 kB/s, and needs tens of MB of tables while it runs. 9 is
/// the cheaper trade (`cartpole-lab bench scale` reports size and both times).
const ZSTD_LEVEL: i32 = 9;
/// Most decoded bytes accepted (a recording of the longest run, with room).
pub const MAX_DECODED_BYTES: usize = 512 << 20;

/// The stored layout of one column.
const KIND_DECIMAL: u8 = 0;
const KIND_TEXT: u8 = 1;
/// A velocity column as its residual from the 15 ms least-squares slope of its
/// position column (recording-format.md: `xd`, `thd` are that estimate of `x`,
/// `theta`), which the column's own differences cannot predict.
const KIND_SLOPE: u8 = 2;
/// The window of the velocity estimate (recording-format.md, seed eq. 21).
const SLOPE_WINDOW_S: f64 = 0.015;
/// Velocity columns and the position columns they estimate the slope of.
const SLOPE_OF: [(&str, &str); 2] = [("xd", "x"), ("thd", "theta")];
/// The whole CSV kept as text (inside zstd).
const LAYOUT_COLUMNS: u8 = 0;
const LAYOUT_WHOLE: u8 = 1;

/// A stored blob that cannot be decoded (corrupt, or not this codec's).
#[derive(Debug, Clone, PartialEq)]
pub struct CodecError(pub String);

impl fmt::Display for CodecError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "recording blob: {}", self.0)
    }
}

impl std::error::Error for CodecError {}

fn bad(msg: impl Into<String>) -> CodecError {
    CodecError(msg.into())
}

/// Encode a recording's CSV text.
pub fn encode(csv: &str) -> Result<Vec<u8>, CodecError> {
    if let Some(payload) = columns_payload(csv) {
        let blob = pack(LAYOUT_COLUMNS, &payload)?;
        if decode(&blob).ok().as_deref() == Some(csv) {
            return Ok(blob);
        }
    }
    let mut payload = Vec::with_capacity(csv.len() + 8);
    put_bytes(&mut payload, csv.as_bytes());
    pack(LAYOUT_WHOLE, &payload)
}

/// The CSV text of a stored blob.
pub fn decode(blob: &[u8]) -> Result<String, CodecError> {
    let rest = blob
        .strip_prefix(MAGIC.as_slice())
        .ok_or_else(|| bad("not a CPR1 blob"))?;
    let (&layout, z) = rest.split_first().ok_or_else(|| bad("truncated"))?;
    let payload =
        zstd::bulk::decompress(z, MAX_DECODED_BYTES).map_err(|e| bad(format!("zstd: {e}")))?;
    let mut r = Reader {
        buf: &payload,
        pos: 0,
    };
    let text = match layout {
        LAYOUT_WHOLE => String::from_utf8(r.bytes()?.to_vec()).map_err(|_| bad("not UTF-8"))?,
        LAYOUT_COLUMNS => columns_text(&mut r)?,
        other => return Err(bad(format!("unknown layout {other}"))),
    };
    if r.pos != payload.len() {
        return Err(bad("trailing bytes"));
    }
    Ok(text)
}

fn pack(layout: u8, payload: &[u8]) -> Result<Vec<u8>, CodecError> {
    let z = zstd::bulk::compress(payload, ZSTD_LEVEL).map_err(|e| bad(format!("zstd: {e}")))?;
    let mut blob = Vec::with_capacity(z.len() + 5);
    blob.extend_from_slice(MAGIC);
    blob.push(layout);
    blob.extend_from_slice(&z);
    Ok(blob)
}

/// One column of cells.
enum Column<'a> {
    /// Every cell `-?D+.F` with `decimals` digits after the point, read as the
    /// integer `DF` (signed).
    Decimal {
        decimals: u8,
        values: Vec<i64>,
    },
    Text(Vec<&'a str>),
}

/// The column-wise payload, or `None` for a text this layout cannot hold (quotes,
/// carriage returns, ragged rows, no final newline).
fn columns_payload(csv: &str) -> Option<Vec<u8>> {
    if csv.contains(['"', '\r']) || !csv.ends_with('\n') {
        return None;
    }
    let mut lines = csv[..csv.len() - 1].split('\n');
    let header = lines.next()?;
    let ncols = header.split(',').count();
    let mut cells: Vec<Vec<&str>> = vec![Vec::new(); ncols];
    let mut nrows = 0usize;
    for line in lines {
        let mut n = 0;
        for (i, c) in line.split(',').enumerate() {
            cells.get_mut(i)?.push(c);
            n = i + 1;
        }
        if n != ncols {
            return None;
        }
        nrows += 1;
    }
    let names: Vec<&str> = header.split(',').collect();
    let columns: Vec<Column> = cells.iter().map(|c| column(c)).collect();
    let dt = sample_period(&names, &columns);
    let mut out = Vec::with_capacity(nrows * ncols);
    put_bytes(&mut out, header.as_bytes());
    put_uvar(&mut out, nrows as u64);
    for (i, col) in columns.iter().enumerate() {
        match col {
            Column::Decimal { decimals, values } => {
                if let Some(s) = dt.and_then(|dt| slope_residual(&names, &columns, i, dt)) {
                    if deltas_cost(&s.residual) < deltas_cost(values) {
                        out.push(KIND_SLOPE);
                        out.push(*decimals);
                        put_uvar(&mut out, s.source as u64);
                        put_uvar(&mut out, s.taps as u64);
                        out.extend_from_slice(&s.dt.to_bits().to_le_bytes());
                        put_deltas(&mut out, &s.residual);
                        continue;
                    }
                }
                out.push(KIND_DECIMAL);
                out.push(*decimals);
                put_deltas(&mut out, values);
            }
            Column::Text(cells) => {
                out.push(KIND_TEXT);
                for c in cells {
                    put_bytes(&mut out, c.as_bytes());
                }
            }
        }
    }
    Some(out)
}

/// The sample period (s) from the first two times of a fixed-decimal `t` column.
fn sample_period(names: &[&str], columns: &[Column]) -> Option<f64> {
    let i = names.iter().position(|n| *n == "t")?;
    match &columns[i] {
        Column::Decimal { decimals, values } if values.len() >= 2 => {
            let dt = (values[1] - values[0]) as f64 / 10f64.powi(i32::from(*decimals));
            (dt > 0.0 && dt.is_finite()).then_some(dt)
        }
        _ => None,
    }
}

struct Slope {
    source: usize,
    taps: usize,
    dt: f64,
    residual: Vec<i64>,
}

/// Column `i` less the slope of its position column, if it is a velocity column
/// whose position column comes before it.
fn slope_residual(names: &[&str], columns: &[Column], i: usize, dt: f64) -> Option<Slope> {
    let (_, pos) = SLOPE_OF.iter().find(|(v, _)| *v == names[i])?;
    let source = names.iter().position(|n| n == pos).filter(|&s| s < i)?;
    let (
        Column::Decimal {
            decimals: dv,
            values,
        },
        Column::Decimal {
            decimals: dx,
            values: xs,
        },
    ) = (&columns[i], &columns[source])
    else {
        return None;
    };
    let taps = ((SLOPE_WINDOW_S / dt).round() as usize + 1).clamp(2, 1001);
    let pred = slope_prediction(xs, taps, dt, i32::from(*dv) - i32::from(*dx));
    let residual = values
        .iter()
        .zip(&pred)
        .map(|(v, p)| v.wrapping_sub(*p))
        .collect();
    Some(Slope {
        source,
        taps,
        dt,
        residual,
    })
}

/// The least-squares slope of `xs` over the last `taps` samples (the window
/// filled with the first sample at the start, as the estimator starts), in
/// units of `10^-exp` of the column's: seed eq. 21 as `rt_loop::estimator`
/// discretises it. Encoder and decoder run this same function, so its rounding
/// is theirs alike; the residual carries whatever it misses.
fn slope_prediction(xs: &[i64], taps: usize, dt: f64, exp: i32) -> Vec<i64> {
    let jbar = (taps - 1) as f64 / 2.0;
    let ss: f64 = (0..taps).map(|j| (j as f64 - jbar).powi(2)).sum();
    let scale = 10f64.powi(exp);
    let w: Vec<f64> = (0..taps).map(|j| (jbar - j as f64) / (dt * ss)).collect();
    (0..xs.len())
        .map(|i| {
            let mut acc = 0.0;
            for (j, wj) in w.iter().enumerate() {
                acc += wj * xs[i.saturating_sub(j)] as f64;
            }
            let p = (acc * scale).round();
            if p.is_finite() && p.abs() < 9e15 {
                p as i64
            } else {
                0
            }
        })
        .collect()
}

fn column<'a>(cells: &[&'a str]) -> Column<'a> {
    let decimals = cells
        .first()
        .and_then(|c| c.split_once('.'))
        .map(|(_, f)| f.len());
    if let Some(d) = decimals.filter(|&d| (1..=15).contains(&d)) {
        let values: Option<Vec<i64>> = cells.iter().map(|c| fixed(c, d)).collect();
        if let Some(values) = values {
            return Column::Decimal {
                decimals: d as u8,
                values,
            };
        }
    }
    Column::Text(cells.to_vec())
}

/// `-?D+.F` with exactly `d` digits F, no redundant leading zero, and not a
/// negative zero (which the integer cannot carry), as the integer `DF`.
fn fixed(cell: &str, d: usize) -> Option<i64> {
    let (neg, body) = match cell.strip_prefix('-') {
        Some(b) => (true, b),
        None => (false, cell),
    };
    let (int, frac) = body.split_once('.')?;
    let digits = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
    if !digits(int) || !digits(frac) || frac.len() != d || (int.len() > 1 && int.starts_with('0')) {
        return None;
    }
    if int.len() + d > 18 {
        return None;
    }
    let v: i64 = format!("{int}{frac}").parse().ok()?;
    if neg && v == 0 {
        return None;
    }
    Some(if neg { -v } else { v })
}

/// `v / 10^d` with exactly `d` decimals, as `{:.d$}` prints it (digits by hand:
/// this runs once per cell of every download).
fn fmt_fixed(out: &mut String, v: i64, d: usize) {
    // 19 digits of an i64, the point, up to 15 decimals (with leading zeros).
    let mut buf = [0u8; 40];
    let mut a = v.unsigned_abs();
    let mut i = buf.len();
    for _ in 0..d {
        i -= 1;
        buf[i] = b'0' + (a % 10) as u8;
        a /= 10;
    }
    i -= 1;
    buf[i] = b'.';
    loop {
        i -= 1;
        buf[i] = b'0' + (a % 10) as u8;
        a /= 10;
        if a == 0 {
            break;
        }
    }
    if v < 0 {
        out.push('-');
    }
    out.extend(buf[i..].iter().map(|&b| b as char));
}

/// A decoded column: fixed-decimal integers (with their decimals), or text cells.
enum Decoded<'a> {
    Fixed(usize, Vec<i64>),
    Text(Vec<&'a str>),
}

fn columns_text<'a>(r: &mut Reader<'a>) -> Result<String, CodecError> {
    let header = std::str::from_utf8(r.bytes()?).map_err(|_| bad("header not UTF-8"))?;
    let nrows = usize::try_from(r.uvar()?).map_err(|_| bad("row count"))?;
    let ncols = header.split(',').count();
    // Every cell costs at least one payload byte, so a row count past the payload's
    // size is corrupt, not a reason to allocate.
    if nrows.saturating_mul(ncols) > r.buf.len().saturating_mul(8) + 8 {
        return Err(bad("row count larger than the blob"));
    }
    let mut cols: Vec<Decoded<'a>> = Vec::with_capacity(ncols);
    for _ in 0..ncols {
        let col = match r.byte()? {
            KIND_DECIMAL => {
                let d = usize::from(r.byte()?);
                if !(1..=15).contains(&d) {
                    return Err(bad("decimals out of range"));
                }
                Decoded::Fixed(d, r.deltas(nrows)?)
            }
            KIND_SLOPE => {
                let d = usize::from(r.byte()?);
                let source = usize::try_from(r.uvar()?).map_err(|_| bad("slope source"))?;
                let taps = usize::try_from(r.uvar()?).map_err(|_| bad("slope taps"))?;
                let dt = f64::from_bits(u64::from_le_bytes(
                    r.take(8)?.try_into().map_err(|_| bad("slope dt"))?,
                ));
                let Some(Decoded::Fixed(ds, xs)) = cols.get(source) else {
                    return Err(bad("slope source"));
                };
                if !(1..=15).contains(&d)
                    || !(2..=1001).contains(&taps)
                    || dt.is_nan()
                    || dt <= 0.0
                    || xs.len() != nrows
                {
                    return Err(bad("slope parameters"));
                }
                let pred = slope_prediction(xs, taps, dt, d as i32 - *ds as i32);
                let res = r.deltas(nrows)?;
                let values = res
                    .iter()
                    .zip(&pred)
                    .map(|(a, b)| a.wrapping_add(*b))
                    .collect();
                Decoded::Fixed(d, values)
            }
            KIND_TEXT => {
                let mut cells = Vec::with_capacity(nrows);
                for _ in 0..nrows {
                    cells.push(std::str::from_utf8(r.bytes()?).map_err(|_| bad("cell not UTF-8"))?);
                }
                Decoded::Text(cells)
            }
            k => return Err(bad(format!("unknown column kind {k}"))),
        };
        cols.push(col);
    }
    // The rows, written straight into the text (no string per cell).
    let mut out = String::with_capacity(header.len() + 1 + nrows * ncols * 10);
    out.push_str(header);
    out.push('\n');
    for i in 0..nrows {
        for (j, c) in cols.iter().enumerate() {
            if j > 0 {
                out.push(',');
            }
            match c {
                Decoded::Fixed(d, v) => fmt_fixed(&mut out, v[i], *d),
                Decoded::Text(cells) => out.push_str(cells[i]),
            }
        }
        out.push('\n');
    }
    Ok(out)
}

/// The integers as differences of the chosen order (0, 1 or 2: whichever is
/// smallest as varints; time columns are constant in the second difference,
/// positions small in the first), each zigzag varint.
fn put_deltas(out: &mut Vec<u8>, v: &[i64]) {
    let (order, best) = best_deltas(v);
    out.push(order);
    for x in best {
        put_uvar(out, zigzag(x));
    }
}

/// The difference order (0, 1, 2) whose varints are shortest, and those differences.
fn best_deltas(v: &[i64]) -> (u8, Vec<i64>) {
    let d1 = diff(v);
    let d2 = diff(&d1);
    [(0u8, v.to_vec()), (1, d1), (2, d2)]
        .into_iter()
        .min_by_key(|(_, s)| varints_len(s))
        .unwrap_or((0, Vec::new()))
}

/// Bytes of `v` as the best differences' varints (a proxy for its zstd size).
fn deltas_cost(v: &[i64]) -> usize {
    varints_len(&best_deltas(v).1)
}

fn varints_len(s: &[i64]) -> usize {
    s.iter().map(|&x| uvar_len(zigzag(x))).sum()
}

/// First differences, the first value kept (wrapping: a corrupt blob must not
/// panic on overflow, and valid data never wraps).
fn diff(v: &[i64]) -> Vec<i64> {
    let mut prev = 0i64;
    v.iter()
        .map(|&x| {
            let d = x.wrapping_sub(prev);
            prev = x;
            d
        })
        .collect()
}

fn undiff(v: &mut [i64]) {
    let mut acc = 0i64;
    for x in v.iter_mut() {
        acc = acc.wrapping_add(*x);
        *x = acc;
    }
}

fn zigzag(x: i64) -> u64 {
    ((x << 1) ^ (x >> 63)) as u64
}

fn unzigzag(u: u64) -> i64 {
    ((u >> 1) as i64) ^ -((u & 1) as i64)
}

fn uvar_len(mut u: u64) -> usize {
    let mut n = 1;
    while u >= 0x80 {
        u >>= 7;
        n += 1;
    }
    n
}

fn put_uvar(out: &mut Vec<u8>, mut u: u64) {
    while u >= 0x80 {
        out.push((u as u8) | 0x80);
        u >>= 7;
    }
    out.push(u as u8);
}

fn put_bytes(out: &mut Vec<u8>, b: &[u8]) {
    put_uvar(out, b.len() as u64);
    out.extend_from_slice(b);
}

struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn byte(&mut self) -> Result<u8, CodecError> {
        let b = *self.buf.get(self.pos).ok_or_else(|| bad("truncated"))?;
        self.pos += 1;
        Ok(b)
    }

    fn uvar(&mut self) -> Result<u64, CodecError> {
        let mut u = 0u64;
        for shift in (0..64).step_by(7) {
            let b = self.byte()?;
            u |= u64::from(b & 0x7f) << shift;
            if b < 0x80 {
                return Ok(u);
            }
        }
        Err(bad("varint too long"))
    }

    fn bytes(&mut self) -> Result<&'a [u8], CodecError> {
        let n = usize::try_from(self.uvar()?).map_err(|_| bad("length"))?;
        self.take(n)
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], CodecError> {
        let end = self
            .pos
            .checked_add(n)
            .filter(|&e| e <= self.buf.len())
            .ok_or_else(|| bad("truncated"))?;
        let s = &self.buf[self.pos..end];
        self.pos = end;
        Ok(s)
    }

    fn deltas(&mut self, n: usize) -> Result<Vec<i64>, CodecError> {
        let order = self.byte()?;
        if order > 2 {
            return Err(bad("delta order"));
        }
        let mut v = Vec::with_capacity(n);
        for _ in 0..n {
            v.push(unzigzag(self.uvar()?));
        }
        for _ in 0..order {
            undiff(&mut v);
        }
        Ok(v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn round_trip(csv: &str) -> Vec<u8> {
        let blob = encode(csv).unwrap();
        assert_eq!(decode(&blob).unwrap(), csv);
        blob
    }

    #[test]
    fn fixed_decimal_columns_round_trip_byte_for_byte() {
        let csv = "t,x,theta,u,r\n0.000000,0.0000000,3.1415927,-0.01465,0.050000\n\
                   0.000500,-0.0000526,3.1400000,12.00000,0.050000\n\
                   0.001000,10.0000526,0.0015340,-15.00000,-0.050000\n";
        let blob = round_trip(csv);
        assert_eq!(blob[4], LAYOUT_COLUMNS);
    }

    /// Stored bytes per second of run.
    fn rate(csv: &str, duration_s: f64) -> f64 {
        round_trip(csv).len() as f64 / duration_s
    }

    #[test]
    fn a_simulated_2khz_run_takes_under_5_kb_per_second() {
        // The paper's gantry experiment (Fig. 9) with its velocity columns, as a
        // virtual job records it.
        let exp = rt_loop::sim::Experiment::state_feedback(
            rt_loop::RigParams::default(),
            rt_loop::Configuration::Gantry,
            [134.67, 45.15, -55.60, 4.09, -146.18],
            rt_loop::reference::Reference::Square {
                amplitude: 0.05,
                period: 8.0,
            },
            20.0,
        );
        let rec = rt_loop::sim::simulate(&exp).recording;
        assert!(rec.xd.is_some() && rec.thd.is_some());
        let csv = rec.csv_string();
        let r = rate(&csv, rec.duration());
        assert!(r <= 5000.0, "{r:.0} B/s");
        // Parsed back, the samples are the export's.
        let back = decode(&encode(&csv).unwrap()).unwrap();
        let parsed =
            rt_loop::recording::Recording::from_reader(&rec.sidecar_json(), back.as_bytes(), "t")
                .unwrap();
        assert_eq!(parsed.csv_string(), csv);
    }

    #[test]
    fn a_reference_rig_recording_round_trips_under_5_kb_per_second() {
        // tests/data/gantry_square_p1.csv: a 16 s reference-rig recording (4
        // decimals of time, no velocity columns).
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../tests/data/gantry_square_p1.csv"
        );
        let csv = std::fs::read_to_string(path).unwrap();
        let r = rate(&csv, 16.0);
        assert!(r <= 5000.0, "{r:.0} B/s");
    }

    #[test]
    fn fixed_cells_print_as_the_csv_writer_prints_them() {
        for (v, d) in [
            (0i64, 1usize),
            (5, 7),
            (-5, 7),
            (12_345_678, 3),
            (-1, 1),
            (i64::MIN, 15),
            (i64::MAX, 1),
        ] {
            let mut s = String::new();
            fmt_fixed(&mut s, v, d);
            let want = if v == i64::MIN {
                "-9223.372036854775808".to_string()
            } else {
                let p = 10i128.pow(d as u32);
                let a = (v as i128).abs();
                format!(
                    "{}{}.{:0d$}",
                    if v < 0 { "-" } else { "" },
                    a / p,
                    a % p,
                    d = d
                )
            };
            assert_eq!(s, want);
        }
    }

    #[test]
    fn odd_cells_are_kept_as_text() {
        // Negative zero, the shortest float form, a redundant leading zero, a
        // changing number of decimals, an empty cell.
        for csv in [
            "t,x\n0.000,-0.000\n0.001,0.002\n",
            "t,extra\n0.0005,1e-7\n0.0010,0.30000000000000004\n",
            "t,x\n0.5,00.5\n",
            "t,x\n0.5,0.25\n1.0,0.5\n",
            "t,x\n0.5,\n",
            "t\n",
        ] {
            round_trip(csv);
        }
    }

    #[test]
    fn texts_it_cannot_split_are_kept_whole() {
        for csv in [
            "t,x\r\n0.5,0.5\r\n",
            "t,x\n0.5\n",
            "t,x\n0.5,0.5",
            "",
            "a,\"b,c\"\n",
        ] {
            let blob = round_trip(csv);
            assert_eq!(blob[4], LAYOUT_WHOLE, "{csv:?}");
        }
    }

    #[test]
    fn corrupt_blobs_are_errors_not_panics() {
        let blob = encode("t,x\n0.5,0.25\n1.0,0.50\n").unwrap();
        assert!(decode(b"nope").is_err());
        assert!(decode(&blob[..6]).is_err());
        let mut flipped = blob.clone();
        for i in 5..flipped.len() {
            flipped[i] ^= 0x5a;
            let _ = decode(&flipped);
            flipped[i] ^= 0x5a;
        }
    }
}
