// The gpu-optimized depth read-back against real WebGL2 textures in headless Chromium
// (SwiftShader): a known depth ramp in every format × layout × depth encoding a device gives
// (float32, luminance-alpha, unsigned-short as R16UI — Quest Browser since v68 — and as a
// normalised 16-bit texture; 2D and texture arrays; metres and window-space depth between
// near/far planes, infinite far too) must read back within 1 mm.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { existsSync } from 'node:fs';
import { resolve } from 'node:path';
import { browserPath, root, SWIFTSHADER_GL, withPage } from './browser.mjs';

const ready = existsSync(browserPath) && existsSync(resolve(root, 'tests/node_modules/playwright-core'));

test('gpu-optimized depth reads back within 1 mm in every format, layout and encoding', { skip: !ready && 'needs /usr/bin/chromium and tests/node_modules', timeout: 180_000 }, async () => {
  await withPage('tests/e2e/depth-readback.html', SWIFTSHADER_GL, async (page, problems) => {
    await page.waitForFunction(() => window.__readback?.done, null, { timeout: 150_000 });
    const { results, error, mislabelled } = await page.evaluate(() => window.__readback);
    assert.equal(error, null);
    for (const r of results) console.log(`${r.name}, ${r.layout}: worst ${r.worstMm.toFixed(3)} mm (${r.status}${r.status === 'ok' ? '' : `: ${r.detail}`})`);
    assert.equal(results.length, 14);
    for (const r of results) {
      assert.ok(r.worstMm <= 1, `${r.name}, ${r.layout}: worst ${r.worstMm} mm (${r.status}: ${r.detail})`);
      assert.equal(r.status, 'ok', `${r.name}, ${r.layout}`);
      assert.deepEqual(r.first, { depth: false, status: 'waiting' }, `${r.name}, ${r.layout}: the first read`);
    }
    // A texture that cannot be read says so with the GL error, instead of giving zeros.
    console.log(`R16UI read as float32: ${mislabelled.status}: ${mislabelled.detail}`);
    assert.equal(mislabelled.depth, false);
    assert.equal(mislabelled.status, 'readback-failed');
    assert.match(mislabelled.detail, /GL_INVALID_OPERATION reading a float32 2D texture/);
    // WebGL reports the failed draws as console warnings; errors would fail here.
    assert.deepEqual(problems, []);
  });
});
