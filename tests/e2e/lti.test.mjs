// The lab launched from an LMS in headless Chromium, inside an iframe of the LMS's
// course page (docs/lti.md, "Inside the LMS's iframe"). scripts/e2e.sh starts the
// test LMS (tests/lti/lms.py, on the lti1p3platform package) on `localhost` and the
// lab on `127.0.0.1`: two sites, so the lab is a third party in the frame, and
// Chromium runs with third-party cookies blocked. An instructor's launch lands on
// the assignments page signed in, a student's on the dashboard; neither holds a lab
// cookie (the frame's session is the launch's bearer token). Deep linking places an
// assignment from the lab's picker in the frame; a student's launch of it lands on
// its attempt page, the instructor's on its gradebook.

import { test, before, after } from "node:test";
import assert from "node:assert/strict";
import { mkdirSync, mkdtempSync, rmSync } from "node:fs";
import { tmpdir } from "node:os";
import { dirname, join } from "node:path";
import { fileURLToPath } from "node:url";
import { chromium } from "playwright-core";

const here = dirname(fileURLToPath(import.meta.url));
const LAB = process.env.LAB_URL ?? "http://127.0.0.1:8080";
const LMS = process.env.LMS_URL;
const SHOTS = process.env.SCREENSHOTS ?? join(here, "screenshots");
mkdirSync(SHOTS, { recursive: true });

let context;
let profile;
const pageErrors = [];

before(async () => {
  assert.ok(LMS, "LMS_URL: scripts/e2e.sh starts the test LMS and passes its address");
  profile = mkdtempSync(join(tmpdir(), "cartpole-e2e-lti-"));
  context = await chromium.launchPersistentContext(profile, {
    executablePath: "/usr/bin/chromium",
    headless: true,
    args: [
      "--headless",
      "--no-sandbox",
      "--disable-gpu",
      "--no-first-run",
      "--disable-background-networking",
      "--disable-component-update",
      "--disable-sync",
      // Third-party cookies blocked, as browsers now do by default.
      "--test-third-party-cookie-phaseout",
    ],
    viewport: { width: 1280, height: 900 },
  });
  context.setDefaultTimeout(60000);
});

after(async () => {
  await context?.close();
  if (profile) rmSync(profile, { recursive: true, force: true });
});

/** Open the LMS course page as `query` and wait for the lab's frame to sign in. */
async function launchInFrame(query) {
  const page = await context.newPage();
  page.on("pageerror", (e) => pageErrors.push(String(e)));
  // The session the frame gets for its launch code (read off the wire: the page
  // keeps it in memory only, storage being denied to a third-party frame).
  const session = page.waitForResponse((r) => r.url() === `${LAB}/api/lti/session`);
  await page.goto(`${LMS}/course?${query}`);
  const answer = await session;
  assert.equal(answer.status(), 200, "the frame exchanged its launch code for a session");
  const { token } = await answer.json();
  const frame = page.frameLocator("#tool");
  const who = frame.locator("header .who");
  await who.waitFor();
  const labFrame = page.frames().find((f) => f.url().startsWith(LAB));
  assert.ok(labFrame, `the iframe shows the lab (${page.frames().map((f) => f.url())})`);
  return { page, who: (await who.textContent()) ?? "", url: labFrame.url(), token };
}

test("an instructor and a student launch the lab inside the LMS's iframe, signed in", async () => {
  const prof = await launchInFrame("user=prof&role=Instructor");
  assert.match(prof.who, /^Prof-\w+ \(instructor\)/, prof.who);
  assert.ok(new URL(prof.url).hash.startsWith("#/assignments"), prof.url);
  assert.ok(!prof.url.includes("lti_code"), `the one-time code is dropped from the address: ${prof.url}`);
  await prof.page.frameLocator("#tool").getByRole("heading", { name: "Assignments" }).first().waitFor();
  await prof.page.screenshot({ path: join(SHOTS, "lti-instructor-in-iframe.png") });

  const bob = await launchInFrame("user=bob&role=Learner");
  assert.match(bob.who, /^Bob-\w+ \(student\)/, bob.who);
  assert.equal(new URL(bob.url).hash, "#/");
  await bob.page.frameLocator("#tool").getByRole("heading", { name: /^Hello, Bob-/ }).waitFor();
  await bob.page.screenshot({ path: join(SHOTS, "lti-student-in-iframe.png") });

  // No lab cookie was needed, or set: the frame's session is its bearer token.
  const labCookies = (await context.cookies(LAB)).filter((c) => c.name === "cartpole_session");
  assert.deepEqual(labCookies, []);
  assert.deepEqual(pageErrors, []);
});

const ASSIGNMENT = `
title = "Gantry crane in the LMS"
configuration = "gantry"
duration_s = 6.0
runs_on = "virtual"
[reference]
kind = "square"
amplitude = 0.05
period = 6.0
[[criteria]]
metric = "pendulum_max_dev_rad"
weight = 1
full = 0.05
zero = 0.15
`;

test("deep linking places an assignment that students open in the frame, and instructors its gradebook", async () => {
  const prof = await launchInFrame("user=prof&role=Instructor");
  // The instructor's session (the frame's bearer token) makes an assignment.
  const auth = { Authorization: `Bearer ${prof.token}` };
  const courses = await (await fetch(`${LAB}/api/courses`, { headers: auth })).json();
  const r = await fetch(`${LAB}/api/courses/${courses[0].id}/assignments`, {
    method: "POST",
    headers: { ...auth, "Content-Type": "application/toml" },
    body: ASSIGNMENT,
  });
  const course = { status: r.status, assignment: await r.json() };
  assert.equal(course.status, 201, JSON.stringify(course));
  const aid = course.assignment.id;

  // "Add an activity": the lab's picker in the frame; the pick goes back to the LMS.
  const dl = await context.newPage();
  await dl.goto(`${LMS}/course?user=prof&role=Instructor&deep_link=1`);
  const picker = dl.frameLocator("#tool");
  await picker.getByRole("button", { name: "Assignment: Gantry crane in the LMS" }).click();
  await picker.locator("#lms-added").waitFor();
  const item = await picker.locator("li[data-item]").getAttribute("data-item");
  await dl.screenshot({ path: join(SHOTS, "lti-deep-linked.png") });

  const bob = await launchInFrame(`user=bob&role=Learner&item=${item}`);
  assert.equal(new URL(bob.url).hash, `#/new?assignment=${aid}`);
  await bob.page.frameLocator("#tool").getByRole("heading", { name: "Attempt: Gantry crane in the LMS" }).waitFor();
  await bob.page.screenshot({ path: join(SHOTS, "lti-student-assignment-in-iframe.png") });

  const prof2 = await launchInFrame(`user=prof&role=Instructor&item=${item}`);
  assert.equal(new URL(prof2.url).hash, `#/gradebook?assignment=${aid}`);
  await prof2.page.frameLocator("#tool").getByRole("heading", { name: "Gradebook" }).waitFor();
  assert.deepEqual(pageErrors, []);
});

test("a refused launch shows the lab's error page in the frame", async () => {
  const page = await context.newPage();
  await page.goto(`${LMS}/course?user=mallory&role=Instructor&mode=expired`);
  const err = page.frameLocator("#tool").locator("#lti-error-field");
  await err.waitFor();
  assert.equal(await err.textContent(), "exp");
  await page.screenshot({ path: join(SHOTS, "lti-refused-in-iframe.png") });
});
