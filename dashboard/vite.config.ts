import { defineConfig } from "vitest/config";

// The server serves dist/ at /; assets are referenced relatively.
export default defineConfig({
  base: "./",
  // One bundle (three.js is most of it) served from the embedded files: no chunking to tune.
  build: { outDir: "dist", emptyOutDir: true, sourcemap: false, chunkSizeWarningLimit: 1200 },
  test: { include: ["tests/unit/**/*.test.ts"] },
});
