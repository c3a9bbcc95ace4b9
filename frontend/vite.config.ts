// Vite build of the clinician web app. The output goes straight into backend/static, which the FastAPI app
// serves at / (with a fallback to index.html for client-side routes).
import { defineConfig } from "vitest/config";

const backend = process.env.EXO_BACKEND_URL ?? "http://127.0.0.1:8000";

export default defineConfig({
  oxc: { jsx: { runtime: "automatic", importSource: "preact" } },
  build: {
    outDir: "../backend/static",
    emptyOutDir: true,
    target: "es2022",
    sourcemap: false,
    chunkSizeWarningLimit: 200,
  },
  server: {
    port: 5173,
    proxy: {
      "/api": { target: backend, ws: true, changeOrigin: false },
      "/healthz": backend,
      "/openapi.json": backend,
    },
  },
  test: {
    environment: "happy-dom",
    include: ["src/**/*.test.ts", "src/**/*.test.tsx"],
  },
});
