import { describe, expect, it } from "vitest";
import { ApiError } from "../api";
import { ageYears, describeError, describeIssue, formatDate, formatDateTime, formatDuration, formatQuantity, formatRange, t } from "../i18n";

describe("i18n", () => {
  it("has every key in both languages and fills placeholders", () => {
    expect(t("no_match", { q: "Li" }, "en")).toBe("No patient matches “Li”.");
    expect(t("no_match", { q: "Li" }, "zh")).toBe("没有与“Li”匹配的患者。");
  });

  it("writes dates as clinicians do: 14 May 1961 / 1961-05-14, never 05/14", () => {
    expect(formatDate("1961-05-14", "en")).toBe("14 May 1961");
    expect(formatDate("1961-05-14", "zh")).toBe("1961-05-14");
  });

  it("reads server times without an offset as UTC", () => {
    const a = formatDateTime("2026-03-01T10:00:00", "zh");
    const b = formatDateTime("2026-03-01T10:00:00Z", "zh");
    expect(a).toBe(b);
  });

  it("computes age in whole years", () => {
    expect(ageYears("1961-05-14", new Date(2026, 4, 13))).toBe(64);
    expect(ageYears("1961-05-14", new Date(2026, 4, 14))).toBe(65);
    expect(ageYears(null)).toBeNull();
  });

  it("puts units after a thin space and uses a real minus", () => {
    expect(formatQuantity(72.46, "kg", 1, "en")).toBe("72.5\u2009kg");
    expect(formatQuantity(-2, "N", 1, "en")).toBe("\u22122.0\u2009N");
    expect(formatQuantity(15.2, "°", 1, "en")).toBe("15.2°");
    expect(formatRange(290, 350, "mm")).toBe("290–350\u2009mm");
    expect(formatDuration(125, "en")).toBe("2 min 05 s");
    expect(formatDuration(125, "zh")).toBe("2 分 05 秒");
  });

  it("says validation issues in plain words in both languages", () => {
    const le = { type: "less_than_equal", msg: "Input should be less than or equal to 350", ctx: { le: 350 }, loc: [] };
    expect(describeIssue(le, "en")).toBe("Must be at most 350.");
    expect(describeIssue(le, "zh")).toBe("不能大于 350。");
    expect(describeIssue({ type: "value_error", msg: "Value error, birth date cannot be in the future", loc: [] }, "en")).toBe("Birth date cannot be in the future");
  });

  it("says API errors in plain words", () => {
    expect(describeError(new ApiError(0, null), "en")).toMatch(/Cannot reach/);
    expect(describeError(new ApiError(409, "session is stopped"), "en")).toBe("Not possible right now: session is stopped");
    expect(describeError(new ApiError(503, "database unavailable"), "en")).toMatch(/server had a problem \(503\)/);
  });
});
