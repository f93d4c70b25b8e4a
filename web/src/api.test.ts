// How the pages word the server's answers when a call fails.

import { describe, expect, it } from "vitest";
import { errorMessage } from "./api";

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
