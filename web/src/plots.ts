// Plots with uPlot: live strip charts fed by the 100 Hz stream, and the
// interactive result plots (drag to zoom, wheel to zoom, buttons and arrow
// keys to pan, legend clicks toggle series).

import uPlot from "uplot";
import "uplot/dist/uPlot.min.css";
import { h } from "./ui";

export interface SeriesDef {
  label: string;
  unit: string;
  color: string;
  dash?: number[];
  /** Line width (CSS px), 1.5 by default. */
  width?: number;
}

const PALETTE = { x: "#1d4ed8", r: "#c2410c", theta: "#047857", u: "#7c3aed", sim: "#6b7280" };
export { PALETTE };

function widthOf(el: HTMLElement): number {
  return Math.max(260, Math.floor(el.clientWidth || el.getBoundingClientRect().width || 600));
}

function makeSeries(defs: SeriesDef[], xLabel = "t (s)"): uPlot.Series[] {
  return [
    { label: xLabel },
    ...defs.map((d) => ({
      label: d.unit ? `${d.label} (${d.unit})` : d.label,
      stroke: d.color,
      width: d.width ?? 1.5,
      dash: d.dash,
      points: { show: false },
      value: (_u: uPlot, v: number | null) => (v === null || v === undefined ? "—" : v.toFixed(4)),
    })),
  ];
}

/** Keeps a plot as wide as its container (phones rotate, windows resize). */
function autoWidth(plot: uPlot, host: HTMLElement, height: number): void {
  new ResizeObserver(() => {
    const w = widthOf(host);
    if (Math.abs(w - plot.width) > 2) plot.setSize({ width: w, height });
  }).observe(host);
}

/**
 * A strip chart of the last `windowS` seconds, at the stream's rate: samples
 * go into preallocated ring buffers; the chart is redrawn once per animation
 * frame with whatever arrived, so a 100 Hz stream draws smoothly at 60 fps.
 */
export class StripChart {
  readonly el: HTMLElement;
  private plot: uPlot | null = null;
  private cap: number;
  private n = 0;
  private head = 0;
  private t: Float64Array;
  private ys: Float64Array[];
  private dirty = false;

  constructor(
    title: string,
    private defs: SeriesDef[],
    private windowS = 10,
    rateHz = 100,
    private height = 160,
  ) {
    this.cap = Math.ceil(windowS * rateHz * 1.2);
    this.t = new Float64Array(this.cap);
    this.ys = defs.map(() => new Float64Array(this.cap));
    this.el = h("figure", { class: "chart" }, h("figcaption", {}, title));
    requestAnimationFrame(() => this.mount());
  }

  private mount(): void {
    this.plot = new uPlot(
      {
        width: widthOf(this.el),
        height: this.height,
        series: makeSeries(this.defs),
        scales: { x: { time: false } },
        axes: [{}, { size: 60 }],
        legend: { live: false },
        cursor: { drag: { x: false, y: false } },
      },
      [[], ...this.defs.map(() => [])],
      this.el,
    );
    autoWidth(this.plot, this.el, this.height);
  }

  push(t: number, values: (number | null | undefined)[]): void {
    const i = this.head;
    this.t[i] = t;
    for (let k = 0; k < this.ys.length; k++) {
      const v = values[k];
      this.ys[k][i] = typeof v === "number" ? v : NaN;
    }
    this.head = (i + 1) % this.cap;
    if (this.n < this.cap) this.n++;
    if (!this.dirty) {
      this.dirty = true;
      requestAnimationFrame(() => this.redraw());
    }
  }

  clear(): void {
    this.n = 0;
    this.head = 0;
  }

  private redraw(): void {
    this.dirty = false;
    if (!this.plot || this.n === 0) return;
    const start = (this.head - this.n + this.cap) % this.cap;
    const latest = this.t[(this.head - 1 + this.cap) % this.cap];
    const ts: number[] = [];
    const cols: (number | null)[][] = this.ys.map(() => []);
    for (let j = 0; j < this.n; j++) {
      const i = (start + j) % this.cap;
      if (this.t[i] < latest - this.windowS) continue;
      ts.push(this.t[i]);
      for (let k = 0; k < this.ys.length; k++) {
        const v = this.ys[k][i];
        cols[k].push(Number.isNaN(v) ? null : v);
      }
    }
    this.plot.batch(() => {
      this.plot!.setData([ts, ...cols] as uPlot.AlignedData, false);
      this.plot!.setScale("x", { min: Math.max(0, latest - this.windowS), max: Math.max(this.windowS, latest) });
      const lo = Math.min(...cols.flatMap((c) => c.filter((v): v is number => v !== null)));
      const hi = Math.max(...cols.flatMap((c) => c.filter((v): v is number => v !== null)));
      if (Number.isFinite(lo) && Number.isFinite(hi)) {
        const pad = Math.max((hi - lo) * 0.1, 1e-3);
        this.plot!.setScale("y", { min: lo - pad, max: hi + pad });
      }
    });
  }
}

/** A y range just around the data (uPlot's default snaps a flat signal such as theta = pi to 0..6). */
function padRange(_u: uPlot, min: number | null, max: number | null): [number, number] {
  if (min === null || max === null) return [0, 1];
  const pad = Math.max((max - min) * 0.08, 1e-3 * Math.max(1, Math.abs(max)));
  return [min - pad, max + pad];
}

/** Wheel zoom about the cursor and shift-/middle-drag pan on the x axis. */
function wheelPanPlugin(): uPlot.Plugin {
  return {
    hooks: {
      ready: (u: uPlot) => {
        const over = u.over;
        over.addEventListener(
          "wheel",
          (e: WheelEvent) => {
            e.preventDefault();
            const { min, max } = u.scales.x;
            if (min === undefined || max === undefined) return;
            const at = u.posToVal(e.offsetX, "x");
            const f = e.deltaY < 0 ? 0.8 : 1.25;
            u.setScale("x", { min: at - (at - min) * f, max: at + (max - at) * f });
          },
          { passive: false },
        );
        over.addEventListener("mousedown", (e: MouseEvent) => {
          if (!(e.shiftKey || e.button === 1)) return;
          e.preventDefault();
          e.stopPropagation();
          const x0 = e.clientX;
          const { min, max } = u.scales.x;
          if (min === undefined || max === undefined) return;
          const perPx = (max - min) / u.bbox.width * devicePixelRatio;
          const move = (m: MouseEvent) => {
            const d = (m.clientX - x0) * perPx;
            u.setScale("x", { min: min - d, max: max - d });
          };
          const up = () => {
            window.removeEventListener("mousemove", move);
            window.removeEventListener("mouseup", up);
          };
          window.addEventListener("mousemove", move);
          window.addEventListener("mouseup", up);
        }, true);
      },
    },
  };
}

/** Plots that zoom and pan together, with one cursor across them. */
export class PlotGroup {
  readonly key = `g${Math.random().toString(36).slice(2)}`;
  private plots: uPlot[] = [];
  private busy = false;
  add(p: uPlot): void {
    this.plots.push(p);
  }
  /** Apply one plot's x range to the others (once, not recursively). */
  follow(from: uPlot): void {
    if (this.busy) return;
    this.busy = true;
    const { min, max } = from.scales.x;
    for (const p of this.plots) if (p !== from && min !== undefined && max !== undefined) p.setScale("x", { min, max });
    this.busy = false;
  }
}

/**
 * An interactive plot of one or more signals against time (or another x,
 * `PlotExtras.xLabel`). `data` is [t, y1, y2, ...]; all series share t (the simulated run is resampled onto
 * the recording's time base by the caller).
 */
export interface PlotExtras {
  /** More uPlot plugins (e.g. shading drawn under the series). */
  plugins?: uPlot.Plugin[];
  /** The y range instead of "just around the data". */
  yRange?: uPlot.Range.Function;
  /** What the x axis is, with its unit, instead of "t (s)". */
  xLabel?: string;
}

export function interactivePlot(
  title: string,
  defs: SeriesDef[],
  data: (number | null)[][],
  height = 220,
  group?: PlotGroup,
  extras: PlotExtras = {},
): { el: HTMLElement; plot: () => uPlot | null } {
  const host = h("div", { class: "plot-host" });
  let plot: uPlot | null = null;
  const xMin = data[0].length ? (data[0][0] as number) : 0;
  const xMax = data[0].length ? (data[0][data[0].length - 1] as number) : 1;
  const pan = (frac: number) => {
    if (!plot) return;
    const { min, max } = plot.scales.x;
    if (min === undefined || max === undefined) return;
    const d = (max - min) * frac;
    plot.setScale("x", { min: min + d, max: max + d });
  };
  const zoom = (f: number) => {
    if (!plot) return;
    const { min, max } = plot.scales.x;
    if (min === undefined || max === undefined) return;
    const c = (min + max) / 2;
    plot.setScale("x", { min: c - ((max - min) / 2) * f, max: c + ((max - min) / 2) * f });
  };
  const reset = () => plot?.setScale("x", { min: xMin, max: xMax });
  const btn = (label: string, text: string, fn: () => void) =>
    h("button", { type: "button", class: "small", "aria-label": label, onclick: fn }, text);
  const tools = h(
    "div",
    { class: "plot-tools", role: "toolbar", "aria-label": `${title}: zoom and pan` },
    btn("Pan left", "◀", () => pan(-0.25)),
    btn("Zoom in", "+", () => zoom(0.5)),
    btn("Zoom out", "−", () => zoom(2)),
    btn("Pan right", "▶", () => pan(0.25)),
    btn("Show everything", "Reset", reset),
  );
  const fig = h(
    "figure",
    {
      class: "chart interactive",
      tabindex: "0",
      "aria-label": `${title}. Arrow keys pan, plus and minus zoom, zero resets; drag to zoom; click a legend entry to hide or show it.`,
      onkeydown: ((e: KeyboardEvent) => {
        const k: Record<string, () => void> = {
          ArrowLeft: () => pan(-0.1),
          ArrowRight: () => pan(0.1),
          "+": () => zoom(0.5),
          "=": () => zoom(0.5),
          "-": () => zoom(2),
          "0": reset,
        };
        if (k[e.key]) {
          e.preventDefault();
          k[e.key]();
        }
      }) as EventListener,
    },
    h("figcaption", {}, title),
    tools,
    host,
  );
  requestAnimationFrame(() => {
    plot = new uPlot(
      {
        width: widthOf(fig),
        height,
        series: makeSeries(defs, extras.xLabel),
        scales: { x: { time: false }, y: { range: extras.yRange ?? padRange } },
        axes: [{ label: extras.xLabel ?? "t (s)" }, { size: 60 }],
        cursor: { drag: { x: true, y: false, setScale: true }, sync: group ? { key: group.key } : undefined },
        plugins: [wheelPanPlugin(), ...(extras.plugins ?? [])],
        hooks: {
          // The visible time range, for tests and for a screen reader's summary.
          setScale: [
            (u: uPlot, key: string) => {
              if (key !== "x") return;
              fig.dataset.xMin = String(u.scales.x.min);
              fig.dataset.xMax = String(u.scales.x.max);
              group?.follow(u);
            },
          ],
        },
      },
      data as uPlot.AlignedData,
      host,
    );
    group?.add(plot);
    autoWidth(plot, fig, height);
  });
  return { el: fig, plot: () => plot };
}
