// The WebGPU backend in headless Chromium (SwiftShader, a CPU emulation of a GPU): the public
// API tracks the demo's kick on WebGPU and on the CPU and the bodies agree within 1e-3 m; bad
// input is a field-named error; without --enable-unsafe-webgpu (no adapter) 'auto' falls back
// to the CPU and 'webgpu' fails clearly. Needs `scripts/demo.sh --build-only` first.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { existsSync } from 'node:fs';
import { resolve } from 'node:path';
import { browserPath, root, withPage } from './browser.mjs';

const ready = existsSync(browserPath) && existsSync(resolve(root, 'web/assets/sequences/kick/sequence.json')) && existsSync(resolve(root, 'pkg/wasm'));
const skip = !ready && 'needs /usr/bin/chromium and scripts/demo.sh --build-only';

test('WebGPU matches the CPU through the public API (SwiftShader)', { skip, timeout: 600_000 }, async () => {
  await withPage('tests/e2e/webgpu.html?frames=60', ['--disable-gpu', '--enable-unsafe-webgpu'], async (page, problems) => {
    await page.waitForFunction(() => window.__webgpu?.done, null, { timeout: 540_000, polling: 1000 });
    const r = await page.evaluate(() => window.__webgpu);
    assert.equal(r.error, null);
    assert.deepEqual(problems, []);
    assert.deepEqual(r.backends, { gpu: 'webgpu', cpu: 'cpu', auto: 'webgpu' });
    console.log(`adapter ${r.adapter}; 60 frames: max joint difference ${r.maxJointDifference.toExponential(2)} m, evidence ${r.maxEvidenceDifference.toExponential(2)}; median ms per track(): WebGPU ${r.medianMs.webgpu.toFixed(1)}, CPU ${r.medianMs.cpu.toFixed(2)}`);
    assert.ok(r.maxJointDifference < 1e-3, `joints differ by ${r.maxJointDifference} m`);
    assert.ok(r.maxEvidenceDifference < 1e-3, `evidence differs by ${r.maxEvidenceDifference}`);
    assert.match(r.badInput, /head\.position\[1\] is NaN/);
    assert.ok(r.usableAfterError);
    // The first of the burst runs at once; the other two queue and the newest (frame 64) wins.
    assert.deepEqual(r.burstTimes, [62 / 60, 64 / 60, 64 / 60]);
  });
});

test('without a WebGPU adapter, auto falls back to the CPU and webgpu fails clearly', { skip, timeout: 120_000 }, async () => {
  await withPage('tests/e2e/blank.html', ['--disable-gpu'], async (page, problems) => {
    const r = await page.evaluate(async () => {
      const { createBodyTracker } = await import('/pkg/index.js');
      const auto = await createBodyTracker({ backend: 'auto' });
      const forced = await createBodyTracker({ backend: 'webgpu' }).then(() => 'created', (e) => e.message);
      return { backend: auto.backend, fallbackReason: auto.fallbackReason, forced };
    });
    assert.equal(r.backend, 'cpu');
    assert.match(r.fallbackReason, /WebGPU/);
    assert.match(r.forced, /no WebGPU adapter/);
    void problems;
  });
});
