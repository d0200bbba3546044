// Headless Debian Chromium on a page of this repository, served by scripts/serve.mjs on a
// random port: `body(page, problems)` runs with the page open; `problems` collects page errors
// and console errors. For the e2e tests and the WebGPU soak.
import { spawn } from 'node:child_process';
import { resolve } from 'node:path';
import { chromium } from 'playwright-core';

export const root = resolve(import.meta.dirname, '../..');
export const browserPath = process.env.CHROMIUM ?? '/usr/bin/chromium';
export const FLAGS = ['--headless', '--no-sandbox', '--disable-quic', '--no-first-run', '--disable-background-networking', '--disable-component-update', '--disable-sync'];
/** WebGL2 on SwiftShader through ANGLE (the XR and read-back pages). */
export const SWIFTSHADER_GL = ['--use-gl=angle', '--use-angle=swiftshader'];

// Chromium now and then dies while it starts, before any page (a SIGSEGV at launch, seen once
// in a full suite): one more try, so a crash at launch does not fail the test it was for.
export async function launch(args) {
  const options = { executablePath: browserPath, args };
  try {
    return await chromium.launch(options);
  } catch (e) {
    console.error(`chromium did not start (${String(e.message).split('\n')[0]}); trying once more`);
    return chromium.launch(options);
  }
}

/** Resolves once the server prints its first line; rejects if it exits before. */
function serving(server) {
  return new Promise((ok, fail) => {
    server.stdout.once('data', ok);
    server.once('exit', (code) => fail(new Error(`scripts/serve.mjs exited (${code}) before serving`)));
  });
}

/** `options.viewport` sizes the page; `options.before(page, problems, port)` runs before it
 * loads (init scripts, more listeners). The server and browser are closed whatever fails. */
export async function withPage(path, flags, body, { viewport, before } = {}) {
  const port = 9000 + Math.floor(Math.random() * 900);
  const server = spawn('node', [resolve(root, 'scripts/serve.mjs'), '--port', String(port)], { stdio: 'pipe' });
  let browser = null;
  try {
    await serving(server);
    browser = await launch([...FLAGS, ...flags]);
    const page = await browser.newPage(viewport ? { viewport } : {});
    const problems = [];
    page.on('pageerror', (e) => problems.push(String(e)));
    page.on('console', (m) => { if (m.type() === 'error') problems.push(m.text()); });
    await before?.(page, problems, port);
    await page.goto(`http://127.0.0.1:${port}/${path}`);
    return await body(page, problems);
  } finally {
    await browser?.close();
    server.kill();
  }
}
