// ESLint for the dashboard (`npm run lint`, run by scripts/test): the recommended rules of
// ESLint and typescript-eslint. The generated src/contract.ts and src/rest.ts are checked
// too: the generators' output must be clean code.
import js from "@eslint/js";
import globals from "globals";
import tseslint from "typescript-eslint";

export default tseslint.config(
  { ignores: ["dist/", "node_modules/", "test-artifacts/"] },
  js.configs.recommended,
  ...tseslint.configs.recommended,
  { files: ["src/**/*.ts"], languageOptions: { globals: globals.browser } },
  // The browser test runs in Node and hands functions to the page (`page.evaluate`).
  {
    files: ["tests/**/*.mjs", "tests/**/*.ts", "*.config.*"],
    languageOptions: { globals: { ...globals.node, ...globals.browser } },
  },
);
