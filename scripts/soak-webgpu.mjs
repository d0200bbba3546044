// The soak on the WebGPU backend, in headless Chromium (SwiftShader's WebGPU, a CPU emulation
// of a GPU: its latencies say nothing about a real one): tests/e2e/soak.html over FRAMES
// display frames; prints its JSON (latency, JS heap and wasm memory after warm-up).
//   node scripts/soak-webgpu.mjs [FRAMES]      (after scripts/demo.sh --build-only)
import { withPage } from '../tests/e2e/browser.mjs';

const frames = Number(process.argv[2] ?? 2000);
const flags = ['--enable-unsafe-webgpu', '--enable-precise-memory-info', '--js-flags=--expose-gc'];
const result = await withPage(`tests/e2e/soak.html?frames=${frames}`, flags, async (page) => {
  await page.waitForFunction(() => window.__soak?.done, null, { timeout: 3_600_000, polling: 5000 });
  return page.evaluate(() => window.__soak);
});
console.log(JSON.stringify(result, null, 1));
if (result.error || result.nonFiniteBodies > 0 || result.growth_mb.wasm > 1 || result.growth_mb.heap > 1) process.exitCode = 1;
