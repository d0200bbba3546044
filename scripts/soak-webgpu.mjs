// The soak on the WebGPU backend, in headless Chromium (SwiftShader's WebGPU, a CPU emulation
// of a GPU: its latencies say nothing about a real one): tests/e2e/soak.html over FRAMES
// display frames; prints its JSON (latency, JS heap and wasm memory after warm-up).
//   node scripts/soak-webgpu.mjs [FRAMES]      (after scripts/demo.sh --build-only)
import { spawn } from 'node:child_process';
import { resolve } from 'node:path';
import { chromium } from '../tests/node_modules/playwright-core/index.mjs';

const frames = Number(process.argv[2] ?? 2000);
const root = resolve(import.meta.dirname, '..');
const port = 9000 + Math.floor(Math.random() * 900);
const server = spawn('node', [resolve(root, 'scripts/serve.mjs'), '--port', String(port)], { stdio: 'pipe' });
await new Promise((ok) => server.stdout.once('data', ok));
const browser = await chromium.launch({
  executablePath: process.env.CHROMIUM ?? '/usr/bin/chromium',
  args: ['--headless', '--no-sandbox', '--enable-unsafe-webgpu', '--enable-precise-memory-info', '--js-flags=--expose-gc'],
});
try {
  const page = await browser.newPage();
  await page.goto(`http://127.0.0.1:${port}/tests/e2e/soak.html?frames=${frames}`);
  await page.waitForFunction(() => window.__soak?.done, null, { timeout: 3_600_000, polling: 5000 });
  const result = await page.evaluate(() => window.__soak);
  console.log(JSON.stringify(result, null, 1));
  if (result.error || result.nonFiniteBodies > 0 || result.growth_mb.wasm > 1 || result.growth_mb.heap > 1) process.exitCode = 1;
} finally {
  await browser.close();
  server.kill();
}
