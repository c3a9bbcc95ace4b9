import { describe, expect, it, vi } from "vitest";
import { ApiClient, ApiError, fieldErrorsOf, rangesFromSchema } from "../api";

function fakeFetch(status: number, body: unknown, headers: Record<string, string> = { "content-type": "application/json" }) {
  return vi.fn(async (_url: RequestInfo | URL, _init?: RequestInit) =>
    new Response(typeof body === "string" ? body : JSON.stringify(body), { status, headers }),
  );
}

describe("ApiClient", () => {
  it("signs in with the OAuth2 password form and sends the bearer token afterwards", async () => {
    const f = fakeFetch(200, { access_token: "tok", token_type: "bearer", expires_in: 60 });
    const api = new ApiClient({ fetch: f, getToken: () => "abc" });
    const r = await api.login("demo", "pw");
    expect(r.access_token).toBe("tok");
    const [url, init] = f.mock.calls[0];
    expect(url).toBe("/api/v1/auth/token");
    expect(init!.method).toBe("POST");
    expect((init!.headers as Record<string, string>)["Content-Type"]).toBe("application/x-www-form-urlencoded");
    expect(String(init!.body)).toBe("username=demo&password=pw&grant_type=password");
    await api.me();
    expect((f.mock.calls[1][1]!.headers as Record<string, string>).Authorization).toBe("Bearer abc");
  });

  it("puts the search in `q` and leaves empty query values out", async () => {
    const f = fakeFetch(200, { items: [], total: 0 });
    const api = new ApiClient({ fetch: f });
    await api.listPatients({ search: "wang li", limit: 25, offset: 0 });
    expect(f.mock.calls[0][0]).toBe("/api/v1/patients?q=wang+li&limit=25&offset=0");
    await api.listPatients({});
    expect(f.mock.calls[1][0]).toBe("/api/v1/patients");
  });

  it("maps a 422 to field errors keyed by the field name", async () => {
    const detail = [
      { type: "less_than_equal", loc: ["body", "body_mass_kg"], msg: "Input should be less than or equal to 300", ctx: { le: 300 } },
      { type: "missing", loc: ["body", "name"], msg: "Field required" },
    ];
    const api = new ApiClient({ fetch: fakeFetch(422, { detail }) });
    const err = (await api.createPatient({}).catch((e) => e)) as ApiError;
    expect(err).toBeInstanceOf(ApiError);
    expect(err.status).toBe(422);
    expect(err.kind).toBe("validation");
    expect(Object.keys(err.fieldErrors).sort()).toEqual(["body_mass_kg", "name"]);
    expect(err.fieldErrors.body_mass_kg[0].ctx).toEqual({ le: 300 });
  });

  it("keeps nested locations as dotted names and model-level issues under ''", () => {
    const fe = fieldErrorsOf([
      { type: "value_error", loc: ["body", "params", "K1"], msg: "K1 out of range" },
      { type: "value_error", loc: ["body"], msg: "Value error, controller: nope" },
    ]);
    expect(fe["params.K1"][0].msg).toBe("K1 out of range");
    expect(fe[""][0].msg).toContain("controller");
  });

  it("reports a 401 to onUnauthorized, except on the sign-in itself", async () => {
    const seen: number[] = [];
    const api = new ApiClient({ fetch: fakeFetch(401, { detail: "expired" }), onUnauthorized: (e) => seen.push(e.status) });
    await api.me().catch(() => null);
    await api.login("a", "b").catch(() => null);
    expect(seen).toEqual([401]);
  });

  it("turns a network failure into kind 'network' (status 0)", async () => {
    const api = new ApiClient({ fetch: vi.fn(async () => { throw new TypeError("Failed to fetch"); }) });
    const err = (await api.me().catch((e) => e)) as ApiError;
    expect(err.kind).toBe("network");
    expect(err.status).toBe(0);
  });

  it("keeps the server's sentence of a 409", async () => {
    const api = new ApiClient({ fetch: fakeFetch(409, { detail: "session is stopped: only a running session can be paused" }) });
    const err = (await api.action(3, "pause").catch((e) => e)) as ApiError;
    expect(err.kind).toBe("conflict");
    expect(err.serverText).toMatch(/only a running session/);
  });

  it("builds the stream URL with ws:// and the token in the query", () => {
    const api = new ApiClient({ getToken: () => "a b" });
    expect(api.streamUrl(7, { protocol: "http:", host: "127.0.0.1:8000" })).toBe("ws://127.0.0.1:8000/api/v1/sessions/7/stream?token=a%20b");
    expect(api.streamUrl(7, { protocol: "https:", host: "clinic" })).toMatch(/^wss:\/\/clinic\//);
  });

  it("reads the file name of a download", async () => {
    const api = new ApiClient({ fetch: fakeFetch(200, "t_s,q_0\n0,1\n", { "content-type": "text/csv", "content-disposition": 'attachment; filename="session-3.csv"' }) });
    const d = await api.download("/sessions/3/samples", { format: "csv" });
    expect(d.filename).toBe("session-3.csv");
    expect(await d.blob.text()).toContain("t_s,q_0");
  });
});

describe("rangesFromSchema", () => {
  it("follows anyOf [number, null] and enums", () => {
    const doc = {
      components: {
        schemas: {
          PatientCreate: {
            properties: {
              upper_arm_length_mm: { anyOf: [{ type: "number", minimum: 150, maximum: 500 }, { type: "null" }] },
              sex: { anyOf: [{ enum: ["female", "male"], type: "string" }, { type: "null" }] },
              name: { type: "string", maxLength: 200 },
              x: { type: "number", exclusiveMinimum: 0 },
            },
          },
        },
      },
    };
    const r = rangesFromSchema(doc, "PatientCreate");
    expect(r.upper_arm_length_mm).toEqual({ min: 150, max: 500 });
    expect(r.sex.choices).toEqual(["female", "male"]);
    expect(r.name.maxLength).toBe(200);
    expect(r.x).toEqual({ min: 0, exclusiveMin: true });
    expect(rangesFromSchema(doc, "Nope")).toEqual({});
  });
});
