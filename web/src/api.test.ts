// How the pages word the server's answers when a call fails.

import { describe, expect, it } from "vitest";
import { ApiError, errorMessage, retryWhenBusy } from "./api";

describe("errorMessage", () => {
  it("names the field and the reason of the server's error body", () => {
    const body = { error: "validation_failed", field: "reference.period", reason: "must be positive" };
    expect(errorMessage(422, body)).toEqual({ message: "reference.period: must be positive", body });
  });

  it("does not repeat a field the reason already names", () => {
    const body = { error: "conflict", field: "name", reason: "name alice is taken" };
    expect(errorMessage(409, body).message).toBe("name alice is taken");
  });

  it("takes the reason alone when no field is to blame", () => {
    expect(errorMessage(404, { error: "not_found", reason: "no such job" }).message).toBe("no such job");
  });

  it("words the status when the answer is not the server's error body (a proxy's page, no body)", () => {
    expect(errorMessage(401, undefined)).toEqual({ message: "You are not logged in (or your session expired)." });
    expect(errorMessage(502, "<html>Bad Gateway</html>")).toEqual({ message: "The server answered 502." });
    expect(errorMessage(500, { message: "internal" }).body).toBeUndefined();
  });
});

describe("retryWhenBusy", () => {
  const busy = () => new ApiError(503, "busy", { error: "busy", reason: "busy" }, 2);
  const noSleep = () => Promise.resolve();

  it("calls again after a 503 with Retry-After, waiting 1-2 times as long", async () => {
    let calls = 0;
    const waits: number[] = [];
    const slept: number[] = [];
    const r = await retryWhenBusy(
      () => {
        calls++;
        return calls < 3 ? Promise.reject(busy()) : Promise.resolve("in");
      },
      (s) => waits.push(s),
      8,
      (ms) => {
        slept.push(ms);
        return Promise.resolve();
      },
    );
    expect(r).toBe("in");
    expect(calls).toBe(3);
    expect(waits.length).toBe(2);
    for (const ms of slept) expect(ms >= 2000 && ms <= 4000).toBe(true);
  });

  it("gives up after the tries, and never retries another failure", async () => {
    let calls = 0;
    await expect(retryWhenBusy(() => { calls++; return Promise.reject(busy()); }, undefined, 3, noSleep)).rejects.toThrow("busy");
    expect(calls).toBe(3);
    calls = 0;
    const wrong = new ApiError(401, "Wrong name or password.");
    await expect(retryWhenBusy(() => { calls++; return Promise.reject(wrong); }, undefined, 3, noSleep)).rejects.toBe(wrong);
    expect(calls).toBe(1);
    calls = 0;
    const noHint = new ApiError(503, "down");
    await expect(retryWhenBusy(() => { calls++; return Promise.reject(noHint); }, undefined, 3, noSleep)).rejects.toBe(noHint);
    expect(calls).toBe(1);
  });
});
