// End-to-end tests of the lab's web UI in Debian's headless Chromium, against
// the real `cartpole-lab serve` with a fresh database (scripts/e2e.sh starts it
// and passes LAB_URL and the accounts it created).
//
// A student logs in (by keyboard), designs the paper's inverted LQR, sees the
// preview (K, eigenvalues, simulated response), submits it, watches the live
// view move, and opens the results with the virtual run overlaid; on a rig
// whose plant conceals an effect, the diagnosis names it; an instructor creates a course, a slot and an assignment, and exports the
// gradebook. Every page is screenshotted into tests/e2e/screenshots/.

import { test, before, after } from "node:test";
import assert from "node:assert/strict";
import { mkdirSync, mkdtempSync, readFileSync, rmSync } from "node:fs";
import { tmpdir } from "node:os";
import { dirname, join } from "node:path";
import { fileURLToPath } from "node:url";
import { chromium } from "playwright-core";

const here = dirname(fileURLToPath(import.meta.url));
const BASE = process.env.LAB_URL ?? "http://127.0.0.1:8080";
const STUDENT = { name: process.env.STUDENT_NAME ?? "alice", password: process.env.STUDENT_PASSWORD ?? "alice-password" };
const TEACHER = { name: process.env.INSTRUCTOR_NAME ?? "carol", password: process.env.INSTRUCTOR_PASSWORD ?? "carol-password" };
const SHOTS = process.env.SCREENSHOTS ?? join(here, "screenshots");
mkdirSync(SHOTS, { recursive: true });

let context;
let page;
let profile;
const foreign = []; // requests that left the lab's origin
const pageErrors = [];

async function shot(name, target = page) {
  await target.screenshot({ path: join(SHOTS, `${name}.png`), fullPage: true });
}

before(async () => {
  profile = mkdtempSync(join(tmpdir(), "cartpole-e2e-chromium-"));
  context = await chromium.launchPersistentContext(profile, {
    executablePath: "/usr/bin/chromium",
    headless: true,
    args: [
      "--headless",
      "--no-sandbox",
      "--disable-gpu",
      "--disable-quic",
      "--no-first-run",
      "--disable-background-networking",
      "--disable-component-update",
      "--disable-sync",
    ],
    viewport: { width: 1280, height: 900 },
    acceptDownloads: true,
  });
  // Every wait is on the page's state; the timeout only says how long a loaded
  // machine may take before that state is called missing.
  context.setDefaultTimeout(60000);
  const origin = new URL(BASE).origin;
  context.on("request", (r) => {
    const u = r.url();
    if (!u.startsWith(origin) && !u.startsWith("data:") && !u.startsWith("blob:")) foreign.push(u);
  });
  page = context.pages()[0] ?? (await context.newPage());
  page.on("pageerror", (e) => pageErrors.push(String(e)));
});

after(async () => {
  await context?.close();
  if (profile) rmSync(profile, { recursive: true, force: true });
});

async function login(who, { keyboard = false } = {}) {
  await page.goto("about:blank"); // a fresh page load, not a same-document hash change
  await page.goto(`${BASE}/#/login`);
  await page.getByRole("heading", { name: "Log in" }).waitFor();
  if (keyboard) {
    // The name field has the focus; Tab goes to the password; Enter submits.
    await page.keyboard.type(who.name);
    await page.keyboard.press("Tab");
    await page.keyboard.type(who.password);
    await page.keyboard.press("Enter");
  } else {
    await page.getByLabel("Name").fill(who.name);
    await page.getByLabel("Password").fill(who.password);
    await page.getByRole("button", { name: "Log in" }).click();
  }
  await page.getByRole("heading", { name: `Hello, ${who.name}` }).waitFor();
  await settled();
}

/** Wait until no section still says "Loading…". */
async function settled() {
  await page.waitForFunction(() => !document.querySelector("main")?.textContent?.includes("Loading…"));
}

/** Follow a link of the main navigation. */
async function navTo(name) {
  await page.getByRole("navigation", { name: "Main" }).getByRole("link", { name, exact: true }).click();
}

/**
 * Reload the results of `job` until its grade is shown (or `timeoutMs`): the shown
 * total ("87.5 / 100") and the attempt's grade as the API reports it
 * (`{total, criteria}`).
 */
async function gradeShown(job, timeoutMs) {
  const deadline = Date.now() + timeoutMs;
  const box = page.locator("section", { has: page.locator("#grade-h") });
  for (;;) {
    // The grade box has looked the attempt up (graded, not yet, or an error).
    await page.waitForFunction(() => {
      const t = document.querySelector("#grade-h")?.parentElement?.textContent ?? "";
      return t.length > 0 && !t.includes("Looking for the assignment");
    });
    const strong = box.locator("#grade .score strong");
    if ((await strong.count()) > 0) {
      const api = await page.evaluate(async (id) => {
        const items = (v) => (Array.isArray(v) ? v : v.items);
        const get = async (path) => items(await (await fetch(path)).json());
        for (const c of await get("/api/courses"))
          for (const a of await get(`/api/courses/${c.id}/assignments`)) {
            const att = (await get(`/api/assignments/${a.id}/attempts`)).find((t) => t.job_id === id);
            if (att) return att.grade?.score ?? null;
          }
        return null;
      }, job);
      assert.ok(api && typeof api.total === "number", `the API's grade of job ${job}: ${JSON.stringify(api)}`);
      return { shown: (await strong.textContent()).trim(), api };
    }
    const text = await box.textContent();
    assert.ok(!/Not graded: /.test(text), `the grading failed: ${text}`);
    assert.ok(/Not graded yet/.test(text), `job ${job} is an attempt at the assignment: ${text}`);
    assert.ok(Date.now() < deadline, `job ${job} not graded within ${timeoutMs / 1000} s: ${text}`);
    await page.reload();
    await page.getByRole("heading", { name: `Experiment #${job}: results` }).waitFor();
  }
}

async function logout() {
  await page.getByRole("button", { name: "Log out" }).click();
  await page.getByRole("heading", { name: "Log in" }).waitFor();
}

/** Switch to a phone-sized viewport and wait until the page has laid itself out for it. */
async function phoneSized() {
  await page.setViewportSize({ width: 390, height: 844 });
  await page.waitForFunction(() => window.innerWidth === 390);
  // Two animation frames: the resize's layout and paint are done.
  await page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
}

const canvasShot = () => page.locator("canvas.rig-canvas").screenshot();
const drawnX = () => page.locator("canvas.rig-canvas").getAttribute("data-cart-x-px");

test("a wrong password is refused with a message", async () => {
  await page.goto(`${BASE}/#/login`);
  await page.getByLabel("Name").fill(STUDENT.name);
  await page.getByLabel("Password").fill("not-the-password");
  await page.getByRole("button", { name: "Log in" }).click();
  await page.locator(".status.error").waitFor();
  assert.equal(await page.getByRole("heading", { name: `Hello, ${STUDENT.name}` }).count(), 0);
});

let jobId;

test("student: log in, design an LQR controller, preview, submit, watch it move, open the results", async () => {
  await login(STUDENT, { keyboard: true });
  await shot("student-dashboard");

  await navTo("New experiment");
  await page.getByRole("heading", { name: "New experiment" }).waitFor();
  await page.getByLabel("Configuration").selectOption("inverted");
  await page.getByLabel("LQR weights Q and R").check();
  const q = [200, 0, 500, 0, 1300];
  for (let i = 0; i < 5; i++) await page.locator(`input[name="q${i + 1}"]`).fill(String(q[i]));
  await page.getByLabel("R (1/N²)").fill("0.35");
  await page.getByLabel("Kind").selectOption("square");
  await page.getByLabel("Amplitude (m)").fill("0.03");
  await page.getByLabel("Period (s)").fill("8");
  await page.getByLabel("Duration (s)").fill("8");
  // Run on the first rig (the e2e server runs simulated rigs): it is then prechecked
  // and queued.
  const targets = await page.getByLabel("Run on").locator("option").evaluateAll((os) => os.map((o) => o.value));
  const target = targets.find((t) => t !== "virtual");
  assert.ok(target, `the form offers the lab's rigs besides the virtual model: ${targets}`);
  await page.getByLabel("Run on").selectOption(target);

  // Preview: the designed K, the closed-loop eigenvalues, the simulated response.
  await page.getByRole("button", { name: "Preview: design and simulate" }).click();
  await page.locator("#eigenvalues li, form .status.error").first().waitFor({ timeout: 30000 });
  if ((await page.locator("form .status.error").count()) > 0) {
    await shot("student-preview");
    assert.fail(`the preview was refused: ${await page.locator("form .status.error").textContent()}`);
  }
  const ev = await page.locator("#eigenvalues li").allTextContents();
  assert.equal(ev.length, 5, `five closed-loop eigenvalues, got ${ev}`);
  // The paper's inverted LQR: {-11.7 +- 8.3i, -1.8 +- 1.9i, -2.1}, all stable.
  assert.ok(ev.every((e) => e.trim().startsWith("-")), `all real parts negative: ${ev}`);
  assert.ok(ev.some((e) => /^-11\.[67]\d* \+ 8\.[23]/.test(e.trim())), `the fast pair near -11.7 + 8.3i: ${ev}`);
  const k1 = Number(await page.locator("#preview-h + div table tbody td").first().textContent());
  assert.ok(Math.abs(k1 - -67.25) / 67.25 < 0.01, `K1 near the paper's -67.25, got ${k1}`);
  assert.ok((await page.locator("#preview-h ~ div .uplot").count()) >= 3, "the simulated response is plotted");
  await shot("student-preview");

  // Submit: to the live view.
  await page.getByRole("button", { name: "Submit experiment" }).click();
  await page.waitForURL(/#\/jobs\/\d+\/live$/);
  jobId = Number(/jobs\/(\d+)/.exec(page.url())[1]);
  await page.locator("canvas.rig-canvas[data-cart-x-px]").waitFor();
  // Wait for the run (a queued rig job shows its position first).
  await page.locator('.live-status[data-status="running"], .live-status[data-status="done"]').waitFor({ timeout: 60000 });
  // Two screenshots of the drawing while the run streams: the cart has moved
  // between them (with the paper's friction the cart first sticks, so keep
  // taking them until it breaks away, as a person watching would).
  await page.waitForFunction(() => /t = [0-9.]+ s/.test(document.querySelector(".readout")?.textContent ?? ""), null, { timeout: 30000 });
  const x1 = Number(await drawnX());
  const a = await canvasShot();
  await shot("student-live");
  await page.waitForFunction(
    (x) => Math.abs(Number(document.querySelector("canvas.rig-canvas")?.dataset.cartXPx) - x) >= 2 || document.querySelector("#open-results"),
    x1,
    { timeout: 30000 },
  );
  const x2 = Number(await drawnX());
  const b = await canvasShot();
  assert.ok(Math.abs(x2 - x1) >= 2, `the drawn cart moves while the run streams (${x1} px -> ${x2} px)`);
  assert.ok(!a.equals(b), "the canvas pixels differ between the two screenshots");
  await shot("student-live-moving");
  const rate = await page.locator("#telemetry").textContent();
  assert.match(rate, /frames received/);

  // The end of the run offers the results.
  await page.locator("#open-results").waitFor({ timeout: 60000 });
  await shot("student-live-done");
  await page.locator("#open-results").click();
  await page.waitForURL(new RegExp(`#/jobs/${jobId}$`));
  await page.getByRole("heading", { name: `Experiment #${jobId}: results` }).waitFor();
  await page.locator("section .uplot").nth(2).waitFor({ timeout: 30000 });
  const legend = await page.locator("section .uplot").first().locator(".u-legend").textContent();
  assert.match(legend, /x \(m\)/);
  assert.match(legend, /x virtual/, "the virtual run of the same job is overlaid");
  assert.match(await page.locator("#metrics").textContent(), /max abs x m/);

  // Zoom with the toolbar: the x axis range shrinks.
  const plot = page.locator("figure.interactive").first();
  const span = async () => Number(await plot.getAttribute("data-x-max")) - Number(await plot.getAttribute("data-x-min"));
  const before = await span();
  await plot.getByRole("button", { name: "Zoom in" }).click();
  await plot.getByRole("button", { name: "Zoom in" }).click();
  const zoomed = await span();
  assert.ok(Math.abs(zoomed - before / 4) < 1e-6 * before, `two zoom-ins show a quarter of the time (${before} s -> ${zoomed} s)`);
  await plot.getByRole("button", { name: "Pan right" }).click();
  assert.ok(Number(await plot.getAttribute("data-x-min")) > 0, "panning moves the window");
  // Toggle a series from the legend.
  const entry = plot.locator(".u-legend .u-series").nth(1);
  await entry.click();
  assert.match((await entry.getAttribute("class")) ?? "", /u-off/);
  await entry.click();
  await shot("student-results");

  // The recording downloads in the interchange format.
  const [dl] = await Promise.all([page.waitForEvent("download"), page.locator("#download-csv").click()]);
  const csv = readFileSync(await dl.path(), "utf8");
  const header = csv.split("\n")[0].split(",");
  for (const c of ["t", "x", "theta", "u"]) assert.ok(header.includes(c), `CSV has a ${c} column: ${header}`);
  assert.ok(csv.split("\n").length > 1000, "the CSV holds the whole run at the control rate");

  // Back on the dashboard the job is listed as done.
  await navTo("Dashboard");
  await page.getByRole("link", { name: `#${jobId}` }).waitFor();
  await logout();
});

test("a refused or invalid controller is explained next to its field", async () => {
  await login(STUDENT);
  await page.goto(`${BASE}/#/new`);
  await page.getByLabel("LQR weights Q and R").check();
  await page.getByLabel("R (1/N²)").fill("-1");
  await page.getByRole("button", { name: "Submit experiment" }).click();
  const msg = await page.locator(".status.error").textContent();
  assert.match(msg, /R|lqr/i, `the message names the field: ${msg}`);
  assert.equal(await page.getByLabel("R (1/N²)").getAttribute("aria-invalid"), "true");

  // A controller that cannot hold the rod up is refused for the rig, with the
  // simulated run that shows why.
  const targets = await page.getByLabel("Run on").locator("option").evaluateAll((os) => os.map((o) => o.value));
  const rig = targets.find((t) => t !== "virtual");
  assert.ok(rig, "the server runs a (simulated) rig");
  await page.getByLabel("Run on").selectOption(rig);
  await page.getByLabel("Configuration").selectOption("inverted");
  await page.getByLabel("Gains K").check();
  for (let i = 0; i < 5; i++) await page.locator(`input[name="k${i + 1}"]`).fill("0");
  await page.getByRole("button", { name: "Submit experiment" }).click();
  const refusal = await page.locator(".status.error").first().textContent();
  assert.match(refusal, /Refused before running on the rig/, refusal);
  await page.locator("#preview-h ~ div .uplot").first().waitFor();
  const why = await page.locator("#preview-h ~ div .status.error").textContent();
  assert.match(why, /falls|unstable|safe part of the track|unsafe/, `explained in plain words: ${why}`);
  await shot("student-refusal");
  await logout();
});

// The rig scripts/e2e.sh started with a concealed effect (`--sim-effect RIG/EFFECT:...`):
// its plant has physics its declared model leaves out, and the diagnosis must name it.
const EFFECT_RIG = process.env.SIM_EFFECT_RIG ?? "sim-2";
const EFFECT = process.env.SIM_EFFECT ?? "force_gain_error:gain=0.8";

test("student: the rig's run differs from its model; Diagnose names the concealed effect and plots before and after", async () => {
  const [effectName, effectParams] = EFFECT.split(":");
  const [paramName, paramValue] = effectParams.split(",")[0].split("=");
  await login(STUDENT);
  await navTo("New experiment");
  await page.getByRole("heading", { name: "New experiment" }).waitFor();
  // The paper's gantry pole placement (Table I's Ip), a 5 cm square, 12 s.
  await page.getByLabel("Configuration").selectOption("gantry");
  await page.getByLabel("Gains K").check();
  const k = [135.1, 45.34, -55.78, 4.149, -146.36];
  for (let i = 0; i < 5; i++) await page.locator(`input[name="k${i + 1}"]`).fill(String(k[i]));
  await page.getByLabel("Kind").selectOption("square");
  await page.getByLabel("Amplitude (m)").fill("0.05");
  await page.getByLabel("Period (s)").fill("8");
  await page.getByLabel("Duration (s)").fill("12");
  await page.getByLabel("Run on").selectOption(EFFECT_RIG);
  await page.getByRole("button", { name: "Submit experiment" }).click();
  await page.waitForURL(/#\/jobs\/\d+\/live$/);
  const id = Number(/jobs\/(\d+)/.exec(page.url())[1]);
  await page.locator("#open-results").waitFor({ timeout: 90000 });
  await page.locator("#open-results").click();
  await page.getByRole("heading", { name: `Experiment #${id}: results` }).waitFor();

  // The options are checked before anything is sent; the message names the field.
  const diagnose = page.getByRole("button", { name: "Diagnose mismatch" });
  await diagnose.waitFor();
  const train = page.getByLabel("Train fraction");
  await train.fill("1.5");
  await diagnose.click();
  const refusal = await page.locator("#diagnosis .status.error").textContent();
  assert.match(refusal, /Train fraction: must be between 0.2 and 0.9/, refusal);
  assert.equal(await train.getAttribute("aria-invalid"), "true");
  await train.fill("0.6");

  // By keyboard: Enter on the focused button; it shows that it is busy while the
  // server works (the answer is held back until the busy state has been seen).
  let release;
  const held = new Promise((resolve) => (release = resolve));
  const diagnoseUrl = `**/api/jobs/${id}/diagnose`;
  await page.route(diagnoseUrl, async (route) => {
    await held;
    await route.continue();
  });
  await diagnose.focus();
  await page.keyboard.press("Enter");
  await page.locator("#diagnose[disabled]").waitFor({ timeout: 5000 });
  assert.equal((await page.locator("#diagnose").textContent()).trim(), "Diagnosing…");
  assert.equal(await page.locator("#diagnosis").getAttribute("aria-busy"), "true");
  release();
  await page.locator("#diagnosis-verdict").waitFor({ timeout: 60000 });
  await page.unroute(diagnoseUrl);
  assert.equal(await page.locator("#diagnose").isDisabled(), false, "the button is back once the answer is drawn");
  assert.equal(await page.locator("#diagnosis-verdict").getAttribute("data-verdict"), "explained", await page.locator("#diagnosis").textContent());
  assert.match(await page.locator("#diagnosis-verdict").textContent(), /Verdict: Explained\./);

  // The concealed effect is the first finding, its parameter fitted near the truth.
  const first = page.locator("#diagnosis-findings tbody tr").first();
  assert.equal(await first.locator("td").nth(1).locator(".effect").textContent(), effectName);
  const params = await first.locator("td").nth(2).textContent();
  const fitted = Number(new RegExp(`${paramName} = (-?[0-9.eE+-]+)`).exec(params)?.[1]);
  const truth = Number(paramValue);
  assert.ok(Math.abs(fitted - truth) <= 0.1 * Math.abs(truth), `${paramName} fitted ${fitted} (${params}), concealed ${truth}`);
  assert.match(await first.locator("td").nth(3).textContent(), /^−\d+ %$/);

  // Held-out RMS per signal: the corrected model is closer than the nominal one.
  const fitRows = await page.locator("#diagnosis-fit tbody tr").evaluateAll((rs) => rs.map((r) => Array.from(r.children, (c) => c.textContent)));
  assert.deepEqual(fitRows.map((r) => r[0]), ["x", "θ"]);
  for (const [signal, before, after, , floor] of fitRows) {
    assert.ok(parseFloat(after) < parseFloat(before), `${signal}: held-out RMS ${before} -> ${after}`);
    assert.ok(parseFloat(floor) > 0, `${signal}: a noise floor (${floor})`);
  }

  // One chart per signal, three lines each, the mismatch windows shaded.
  const charts = page.locator("figure.diagnosis-chart");
  assert.equal(await charts.count(), 2);
  for (let i = 0; i < 2; i++) {
    const c = charts.nth(i);
    await c.locator(".uplot canvas").waitFor();
    const legend = await c.locator(".u-legend").textContent();
    for (const s of ["recording", "nominal model", "corrected model"]) assert.match(legend, new RegExp(s), legend);
    await page.waitForFunction((el) => Number(el.dataset.shaded) >= 0, await c.elementHandle());
    // Pixels drawn: the canvas holds coloured (not white, not transparent) pixels.
    const drawn = await c.locator(".uplot canvas").evaluate((cv) => {
      const d = cv.getContext("2d").getImageData(0, 0, cv.width, cv.height).data;
      let n = 0;
      for (let j = 0; j < d.length; j += 4) if (d[j + 3] > 0 && (d[j] < 200 || d[j + 1] < 200 || d[j + 2] < 200)) n++;
      return n;
    });
    assert.ok(drawn > 1000, `chart ${i} is drawn (${drawn} coloured pixels)`);
  }
  const shaded = await charts.evaluateAll((fs) => fs.map((f) => Number(f.dataset.shaded)));
  assert.ok(shaded.some((n) => n > 0), `mismatch windows are shaded: ${shaded}`);

  // The residual analysis: each signal's whiteness and correlation with the force,
  // and that correlation plotted against lag with the white residual's band.
  const resid = await page.locator("#diagnosis-residuals tbody tr").evaluateAll((rs) => rs.map((r) => Array.from(r.children, (c) => c.textContent)));
  assert.deepEqual(resid.map((r) => r[0]), ["x", "θ"]);
  for (const [signal, auto, input, band] of resid) {
    assert.match(auto, /^(white|not white): peak -?[0-9.]+ at -?[0-9.]+ ms$/, `${signal}: ${auto}`);
    assert.match(input, /^(correlated|within the band): peak -?[0-9.]+ at -?[0-9.]+ ms$/, `${signal}: ${input}`);
    assert.match(band, /^± 0\.[0-9]+$/, `${signal}: ${band}`);
  }
  // A gain error is a force the model misses, in step with the command: its residual follows the force.
  assert.match(resid[0][2], /^correlated/, `x residual against the force: ${resid[0][2]}`);
  const lagCharts = page.locator("figure.residual-chart");
  assert.equal(await lagCharts.count(), 2);
  await lagCharts.first().locator(".uplot canvas").waitFor();
  assert.match(await lagCharts.first().locator(".u-legend").textContent(), /lag \(ms\)/);
  assert.match(await page.locator("#diagnosis-horizons").textContent(), /declared controller/);

  // Zoom by dragging across the first chart: both charts show the dragged span.
  const over = charts.first().locator(".u-over");
  await over.scrollIntoViewIfNeeded();
  const box = await over.boundingBox();
  await page.mouse.move(box.x + box.width * 0.3, box.y + box.height / 2);
  await page.mouse.down();
  await page.mouse.move(box.x + box.width * 0.5, box.y + box.height / 2, { steps: 5 });
  await page.mouse.up();
  const span = async (c) => Number(await c.getAttribute("data-x-max")) - Number(await c.getAttribute("data-x-min"));
  const zoomed = await span(charts.first());
  assert.ok(zoomed > 1.5 && zoomed < 3.5, `a drag over a fifth of 12 s shows about 2.4 s (${zoomed} s)`);
  assert.ok(Math.abs((await span(charts.nth(1))) - zoomed) < 1e-6, "the other chart follows");
  await charts.first().getByRole("button", { name: "Show everything" }).click();

  await page.locator("#diagnosis").scrollIntoViewIfNeeded();
  await shot("student-diagnosis");
  await page.locator("#diagnosis").screenshot({ path: join(SHOTS, "student-diagnosis-section.png") });

  // An unexplained answer says how much the best correction leaves, and where (the
  // server's answer, its verdict and remaining mismatch rewritten on the way).
  await page.route(diagnoseUrl, async (route) => {
    const res = await route.fetch();
    const body = await res.json();
    body.report.verdict = "unexplained";
    body.report.remaining = {
      floors: 6.4,
      nominal_floors: 21.5,
      removed: 0.7,
      windows: [{ t_start: 4.5, t_end: 6.25, signal: "x", score: 9.1, note: "at high cart speed" }],
    };
    await route.fulfill({ response: res, json: body });
  });
  await diagnose.click();
  await page.locator('#diagnosis-verdict[data-verdict="unexplained"]').waitFor({ timeout: 60000 });
  await page.unroute(diagnoseUrl);
  const left = await page.locator("#diagnosis-remaining").textContent();
  assert.match(left, /Left unexplained: 6\.4 noise floors on the held-out part, against 21\.5 noise floors for the declared model; the best correction removed 70 % of the error\./, left);
  assert.match(await page.locator("#diagnosis-remaining tbody tr").first().textContent(), /4\.5.*6\.25.*x.*9\.1.*at high cart speed/);

  // An effect no larger than the declared parameters' tolerances make is said to be
  // those tolerances, not a mismatch.
  await page.route(diagnoseUrl, async (route) => {
    const res = await route.fetch();
    const body = await res.json();
    body.report.verdict = "no_significant_mismatch";
    body.report.diagnosis = [];
    body.report.within_tolerances = { effect: "force_offset", parameters: { offset_n: 0.08 }, floors: 1.4, nominal_floors: 5.9 };
    await route.fulfill({ response: res, json: body });
  });
  await diagnose.click();
  await page.locator('#diagnosis-verdict[data-verdict="no_significant_mismatch"]').waitFor({ timeout: 60000 });
  await page.unroute(diagnoseUrl);
  assert.match(await page.locator("#diagnosis-findings").textContent(), /tolerances/);
  const tolerated = await page.locator("#diagnosis-tolerated").textContent();
  assert.match(tolerated, /force_offset \(offset_n = 0\.0800 N\) takes the held-out error from 5\.9 noise floors to 1\.4 noise floors/, tolerated);

  // On a phone the findings stack and nothing scrolls sideways.
  await phoneSized();
  const overflow = await page.evaluate(() => document.documentElement.scrollWidth - window.innerWidth);
  assert.ok(overflow <= 1, `no sideways scrolling on a phone (overflow ${overflow} px)`);
  await page.locator("#diagnosis").screenshot({ path: join(SHOTS, "phone-diagnosis.png") });
  await page.setViewportSize({ width: 1280, height: 900 });
  await logout();
});

test("instructor: create a course, a slot and an assignment, export the gradebook", async () => {
  await login(TEACHER);
  await shot("instructor-dashboard");

  // A course with the student in it.
  await navTo("Students & courses");
  await page.getByLabel("Course name").fill("Control 2026");
  await page.getByRole("button", { name: "Create course" }).click();
  await page.getByText('Course "Control 2026" created.').waitFor();
  await page.getByLabel("Name", { exact: true }).fill("bob");
  await page.getByLabel("Password", { exact: true }).fill("bob-password-1");
  await page.getByLabel("Enrol in course").selectOption({ label: "Control 2026" });
  await page.getByRole("button", { name: "Add", exact: true }).click();
  await page.getByText("bob added and enrolled.").waitFor();
  await page.getByLabel("…or paste the CSV (header name,password)").fill(`name,password\ndora,dora-password-1\n${STUDENT.name},ignored-password\n`);
  await page.getByLabel("Course", { exact: true }).selectOption({ label: "Control 2026" });
  await page.getByRole("button", { name: "Import" }).click();
  await page.getByText(/Roster imported: 1 new students, 2 enrolled/).waitFor();
  await shot("instructor-people");

  // A slot on the rig for the course.
  await navTo("Timetable");
  await page.getByRole("heading", { name: "Rig timetable" }).waitFor();
  {
    // The server runs simulated rigs: the form to make a slot on one is there.
    await page.getByRole("button", { name: "Create slot" }).waitFor();
    await page.getByLabel("Bookable by").selectOption("course");
    await page.getByRole("button", { name: "Create slot" }).click();
    await page.getByText(/Slot created on/).waitFor();
    assert.ok((await page.locator("table tbody tr").count()) >= 1, "the slot is listed");
    // Move it two hours later.
    const row = page.locator("table tbody tr").first();
    const fromBefore = await row.locator("td").first().textContent();
    await row.getByText("Move or delete").click();
    const later = async (input) => {
      const v = await input.inputValue();
      const d = new Date(new Date(v).getTime() + 2 * 3600e3);
      const p2 = (n) => String(n).padStart(2, "0");
      await input.fill(`${d.getFullYear()}-${p2(d.getMonth() + 1)}-${p2(d.getDate())}T${p2(d.getHours())}:${p2(d.getMinutes())}`);
    };
    const [ns, ne] = [row.locator('input[type="datetime-local"]').nth(0), row.locator('input[type="datetime-local"]').nth(1)];
    await later(ne); // the end first, so the slot never ends before it starts
    await later(ns);
    await row.getByRole("button", { name: "Move" }).click();
    await page.getByText(/Slot moved to/).waitFor();
    const fromAfter = await page.locator("table tbody tr").first().locator("td").first().textContent();
    assert.notEqual(fromAfter, fromBefore, "the slot starts later after the move");
    await shot("instructor-timetable");
  }

  await navTo("Rigs");
  // The timetable's table is on screen until the rigs' replaces it: wait for the
  // rigs' own column, not for any table row.
  await page.locator("table thead th", { hasText: "Attached" }).waitFor();
  await page.locator("table tbody tr").first().waitFor();
  // The e2e server's rigs are simulated on the server itself: attached "here".
  const attachedCol = (await page.locator("table thead th").allTextContents()).indexOf("Attached");
  assert.ok(attachedCol >= 0, "the rigs table says where each rig is attached");
  assert.equal(
    (await page.locator("table tbody tr").first().locator("td").nth(attachedCol).textContent())?.trim(),
    "here",
  );
  await shot("instructor-rigs");

  // An assignment, then its gradebook export.
  await navTo("Assignments");
  await page.getByRole("heading", { name: "New assignment" }).waitFor();
  await settled();
  await page.getByLabel("Title").fill("Balance and track");
  await page.getByLabel("Duration (s)").fill("5");
  await page.getByLabel("Course").selectOption({ label: "Control 2026" });
  await page.getByRole("button", { name: "Create assignment" }).click();
  await page.getByText(/Assignment "Balance and track" created/).waitFor();
  await page.getByRole("button", { name: "Edit" }).first().waitFor();
  await shot("instructor-assignments");
  await logout();

  // The student attempts it with the paper's LQR; the grade and its evidence show.
  await login(STUDENT);
  await page.getByRole("link", { name: "Attempt" }).first().click();
  await page.getByRole("heading", { name: "Attempt: Balance and track" }).waitFor();
  assert.ok(await page.getByLabel("Duration (s)").isDisabled(), "the assignment sets the experiment");
  await page.getByLabel("LQR weights Q and R").check();
  await page.getByRole("button", { name: "Submit experiment" }).click();
  await page.waitForURL(/#\/jobs\/\d+\/live$/);
  const attemptJob = Number(/jobs\/(\d+)/.exec(page.url())[1]);
  // The live view offers the results once the run has ended (however long the
  // queue and the run took on a loaded machine).
  await page.locator("#open-results").waitFor({ timeout: 120000 });
  await page.locator("#open-results").click();
  await page.getByRole("heading", { name: `Experiment #${attemptJob}: results` }).waitFor();
  // The grader works on the run's end event; the results page shows the grade it
  // found when it loaded, so look again until it is there.
  const graded = await gradeShown(attemptJob, 60000);
  const score = Number(/^([0-9.]+) \/ 100$/.exec(graded.shown)?.[1]);
  // The same total the API reports for the attempt, rounded as shown.
  assert.equal(score.toFixed(1), graded.api.total.toFixed(1), `shown ${graded.shown}, API ${JSON.stringify(graded.api)}`);
  // The total is the sum of the criteria's points, each row with its evidence.
  const rows = await page.locator("#grade tbody tr").evaluateAll((rs) => rs.map((r) => Array.from(r.children, (c) => c.textContent)));
  assert.equal(rows.length, graded.api.criteria.length, "every criterion with its value and score");
  const points = rows.reduce((sum, r) => sum + Number(r[5]), 0);
  assert.ok(Math.abs(points - score) <= 0.05 * rows.length + 1e-9, `points ${points} add up to the total ${score}`);
  // The paper's LQR on the default criteria of the form: a passing grade.
  assert.ok(score >= 50, `the paper's LQR scores ${score} / 100`);
  await shot("student-graded");
  await logout();

  // The gradebook ranks the student and exports the same rows.
  await login(TEACHER);
  await navTo("Gradebook");
  await page.getByRole("heading", { name: "Gradebook" }).waitFor();
  const [dl] = await Promise.all([page.waitForEvent("download"), page.locator("#export-csv").click()]);
  const csv = readFileSync(await dl.path(), "utf8");
  const lines = csv.trim().split("\n");
  assert.match(lines[0], /^rank,student,total/, `gradebook CSV header: ${lines[0]}`);
  const alice = lines.find((l) => l.split(",")[1] === STUDENT.name);
  assert.ok(alice && /^1,/.test(alice), `the student who attempted ranks first: ${csv}`);
  assert.equal(Number(alice.split(",")[2]).toFixed(1), score.toFixed(1), `the gradebook's total is the attempt's grade: ${alice}`);
  assert.equal(lines.length, 1 + 3, "one row per student of the course (alice, bob, dora)");
  await shot("instructor-gradebook");
  await logout();
});

test("phone-sized screen: the live view and the form fit", async () => {
  assert.ok(jobId, "the student's job of the test above");
  await phoneSized();
  await login(STUDENT);
  await shot("phone-dashboard");
  await page.goto(`${BASE}/#/jobs/${jobId}/live`);
  await page.locator("canvas.rig-canvas").waitFor();
  // A finished job: the view draws its recording and says so.
  await page.locator(".readout", { hasText: /^Finished/ }).waitFor({ timeout: 30000 });
  const overflow = await page.evaluate(() => document.documentElement.scrollWidth - window.innerWidth);
  assert.ok(overflow <= 1, `no sideways scrolling on a phone (overflow ${overflow} px)`);
  await shot("phone-live");
  await page.goto(`${BASE}/#/new`);
  await page.getByRole("button", { name: "Submit experiment" }).waitFor();
  await shot("phone-new");
  await page.setViewportSize({ width: 1280, height: 900 });
});

test("nothing is fetched from another host, and no script error", () => {
  assert.deepEqual(foreign, []);
  assert.deepEqual(pageErrors, []);
});
