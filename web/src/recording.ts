// Recordings in the interchange format (shared/spec/recording-format.md):
// a CSV with a header line and the columns t, x, theta, u (and r, xd, thd...).

export type Columns = Record<string, Float64Array>;

/**
 * Parse the interchange CSV into named columns. Blank lines and `#` comment lines
 * are skipped; an error names the file's line (1-based) and the column at fault.
 */
export function parseCsv(text: string): Columns {
  const rows: { line: number; text: string }[] = [];
  text.split(/\r?\n/).forEach((l, i) => {
    if (l.trim() !== "" && !l.startsWith("#")) rows.push({ line: i + 1, text: l });
  });
  if (rows.length < 2) throw new Error("the recording is empty");
  const names = rows[0].text.split(",").map((s) => s.trim());
  for (const need of ["t", "x", "theta", "u"]) {
    if (!names.includes(need)) throw new Error(`the recording has no "${need}" column`);
  }
  const n = rows.length - 1;
  const cols: Columns = {};
  for (const name of names) cols[name] = new Float64Array(n);
  for (let i = 0; i < n; i++) {
    const { line, text: row } = rows[i + 1];
    const cells = row.split(",");
    if (cells.length !== names.length) {
      throw new Error(`recording line ${line}: ${cells.length} values for ${names.length} columns`);
    }
    for (let k = 0; k < names.length; k++) {
      const v = Number(cells[k]);
      if (cells[k].trim() === "" || !Number.isFinite(v)) {
        throw new Error(`recording line ${line}: column "${names[k]}" is not a number`);
      }
      cols[names[k]][i] = v;
    }
  }
  return cols;
}

/**
 * Keep at most `max` points per series for drawing (every k-th sample, with
 * the local extremes of x kept implicitly by the small stride: at 2 kHz a
 * stride of 4 still draws every feature of a 10 s run).
 */
export function decimate(cols: Columns, max = 6000): Columns {
  const n = cols.t.length;
  const k = Math.max(1, Math.ceil(n / max));
  if (k === 1) return cols;
  const out: Columns = {};
  const m = Math.ceil(n / k);
  for (const [name, c] of Object.entries(cols)) {
    const d = new Float64Array(m);
    for (let i = 0, j = 0; i < n; i += k, j++) d[j] = c[i];
    out[name] = d;
  }
  return out;
}

/** Linear interpolation of (ts, ys) at the times `at` (null outside). */
export function resample(ts: ArrayLike<number>, ys: ArrayLike<number>, at: ArrayLike<number>): (number | null)[] {
  const out = new Array<number | null>(at.length);
  let j = 0;
  for (let i = 0; i < at.length; i++) {
    const t = at[i];
    if (ts.length === 0 || t < ts[0] || t > ts[ts.length - 1]) {
      out[i] = null;
      continue;
    }
    while (j < ts.length - 2 && ts[j + 1] < t) j++;
    const t0 = ts[j];
    const t1 = ts[Math.min(j + 1, ts.length - 1)];
    const y0 = ys[j];
    const y1 = ys[Math.min(j + 1, ys.length - 1)];
    out[i] = t1 > t0 ? y0 + ((y1 - y0) * (t - t0)) / (t1 - t0) : y0;
  }
  return out;
}

/** Frames as the server sends them for a simulation (`{t: [...], x: [...], ...}`). */
export function framesToColumns(f: Record<string, number[]>): Columns {
  const out: Columns = {};
  for (const [k, v] of Object.entries(f)) if (Array.isArray(v)) out[k] = Float64Array.from(v);
  return out;
}
