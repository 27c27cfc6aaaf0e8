import { defineConfig } from "vitest/config";

// The server serves dist/ at /; assets are referenced relatively.
export default defineConfig({
  base: "./",
  build: { outDir: "dist", emptyOutDir: true, sourcemap: false },
  test: { include: ["tests/unit/**/*.test.ts"] },
});
