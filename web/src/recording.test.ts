// The recording readers the results, live and diagnosis pages draw from.

import { readFileSync } from "node:fs";
import { describe, expect, it } from "vitest";
import { decimate, framesToColumns, parseCsv, resample } from "./recording";

// A recording of the reference rig in the interchange format (tests/data, from
// shared/recordings): gantry, square reference, 16 s at 2 kHz.
const GANTRY_CSV = new URL("../../tests/data/gantry_square_p1.csv", import.meta.url);

describe("parseCsv", () => {
  it("reads a whole recording of the reference rig", () => {
    const c = parseCsv(readFileSync(GANTRY_CSV, "utf8"));
    expect(Object.keys(c)).toEqual(["t", "x", "theta", "u", "r"]);
    expect(c.t.length).toBe(32000);
    expect(c.t[0]).toBe(0);
    expect(c.t[1]).toBeCloseTo(0.0005, 12); // 2 kHz
    expect(c.t[c.t.length - 1]).toBeCloseTo(15.9995, 9);
    expect(c.r[0]).toBe(0.05); // the square starts at +amplitude
  });

  it("keeps the columns in any order, and the optional ones", () => {
    const c = parseCsv("u,theta,t,x,xd\n1.5,3.14,0,0.01,0.2\n-1.5,3.15,0.0005,0.02,0.3\n");
    expect(Array.from(c.t)).toEqual([0, 0.0005]);
    expect(Array.from(c.u)).toEqual([1.5, -1.5]);
    expect(Array.from(c.xd)).toEqual([0.2, 0.3]);
  });

  it("skips blank and comment lines and reads CRLF files", () => {
    const c = parseCsv("# exported by hand\r\nt,x,theta,u\r\n\r\n0,1,2,3\r\n# a note\r\n0.5,4,5,6\r\n");
    expect(Array.from(c.x)).toEqual([1, 4]);
    expect(Array.from(c.u)).toEqual([3, 6]);
  });

  it("names a missing required column", () => {
    expect(() => parseCsv("t,x,u\n0,0,0\n")).toThrow('the recording has no "theta" column');
  });

  it("says an empty recording is empty", () => {
    expect(() => parseCsv("")).toThrow("the recording is empty");
    expect(() => parseCsv("t,x,theta,u\n")).toThrow("the recording is empty");
  });

  it("names the file's line and the column of a bad value, counting skipped lines", () => {
    const text = "# header comment\nt,x,theta,u\n0,0,0,0\n\n0.5,0,oops,0\n";
    expect(() => parseCsv(text)).toThrow('recording line 5: column "theta" is not a number');
    expect(() => parseCsv("t,x,theta,u\n0,0,,0\n")).toThrow('recording line 2: column "theta" is not a number');
    expect(() => parseCsv("t,x,theta,u\n0,0,Infinity,0\n")).toThrow('recording line 2: column "theta"');
  });

  it("refuses a row with too few or too many values", () => {
    expect(() => parseCsv("t,x,theta,u\n0,0,0\n")).toThrow("recording line 2: 3 values for 4 columns");
    expect(() => parseCsv("t,x,theta,u\n0,0,0,0,9\n")).toThrow("recording line 2: 5 values for 4 columns");
  });
});

describe("decimate", () => {
  const ramp = (n: number) => ({ t: Float64Array.from({ length: n }, (_, i) => i * 0.0005), x: Float64Array.from({ length: n }, (_, i) => i) });

  it("leaves a short run as it is", () => {
    const c = ramp(100);
    expect(decimate(c, 100)).toBe(c);
  });

  it("keeps at most max points, every k-th sample from the first, in every column", () => {
    const d = decimate(ramp(32000), 6000); // stride ceil(32000 / 6000) = 6
    expect(d.t.length).toBe(5334);
    expect(d.t.length).toBeLessThanOrEqual(6000);
    expect(d.x[0]).toBe(0);
    expect(d.x[1]).toBe(6);
    expect(d.x[d.x.length - 1]).toBe(31998);
    expect(d.t[1]).toBeCloseTo(6 * 0.0005, 12);
  });
});

describe("resample", () => {
  const ts = [0, 1, 2, 4];
  const ys = [0, 10, 20, 0];

  it("interpolates linearly between samples, also on an uneven time base", () => {
    expect(resample(ts, ys, [0, 0.5, 1, 1.25, 3, 4])).toEqual([0, 5, 10, 12.5, 10, 0]);
  });

  it("is null outside the run", () => {
    expect(resample(ts, ys, [-0.1, 4.1])).toEqual([null, null]);
    expect(resample([], [], [0])).toEqual([null]);
  });

  it("draws the virtual run on the recording's time base", () => {
    const fine = Array.from({ length: 2001 }, (_, i) => i * 0.0005);
    const sine = fine.map((t) => Math.sin(2 * Math.PI * t));
    const at = [0.1, 0.25, 0.7777];
    const out = resample(fine, sine, at);
    // Linear interpolation of a 1 Hz sine sampled at 2 kHz: error below h^2/8 max|y''| = 1.2e-6.
    at.forEach((t, i) => expect(Math.abs((out[i] ?? NaN) - Math.sin(2 * Math.PI * t))).toBeLessThan(1.3e-6));
  });
});

describe("framesToColumns", () => {
  it("turns the precheck's frames into columns", () => {
    const c = framesToColumns({ t: [0, 0.01], x: [0.001, 0.002] });
    expect(c.t).toBeInstanceOf(Float64Array);
    expect(Array.from(c.x)).toEqual([0.001, 0.002]);
  });
});
