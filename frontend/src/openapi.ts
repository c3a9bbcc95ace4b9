/**
 * The server's OpenAPI document, fetched once and cached, so that forms show the ranges the server enforces.
 * Falls back silently to the forms' own ranges when the document or a schema is missing.
 */
import { rangesFromSchema, type FieldRange, type OpenApiDoc } from "./api";
import { api } from "./auth";

let doc: Promise<OpenApiDoc | null> | null = null;

export function openapi(): Promise<OpenApiDoc | null> {
  doc ??= api.openapi().catch(() => null);
  return doc;
}

/** Ranges of the first of `names` that exists in the document ({} if none). */
export async function serverRanges(...names: string[]): Promise<Record<string, FieldRange>> {
  const d = await openapi();
  if (!d) return {};
  for (const n of names) {
    if (d.components?.schemas?.[n]) return rangesFromSchema(d, n);
  }
  return {};
}
