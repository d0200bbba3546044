// Static server for the demo: web/ at /, the npm package (pkg/) at /pkg/, tests/ at /tests/. Only this machine's
// files, no network access. HTTPS when given a certificate (Quest Browser needs a secure
// context: use `adb reverse tcp:PORT tcp:PORT` and http://localhost:PORT, or --cert/--key).
//   node scripts/serve.mjs [--port 8080] [--host 127.0.0.1] [--cert cert.pem --key key.pem]
import { createServer as http } from 'node:http';
import { createServer as https } from 'node:https';
import { readFile, stat } from 'node:fs/promises';
import { extname, join, normalize, resolve } from 'node:path';

const root = resolve(import.meta.dirname, '..');
const args = process.argv.slice(2);
const option = (name, fallback) => (args.includes(name) ? args[args.indexOf(name) + 1] : fallback);
const port = Number(option('--port', 8080));
const host = option('--host', '127.0.0.1');
const types = {
  '.html': 'text/html', '.js': 'text/javascript', '.mjs': 'text/javascript', '.css': 'text/css',
  '.json': 'application/json', '.wasm': 'application/wasm', '.png': 'image/png',
};

function resolvePath(url) {
  const path = normalize(decodeURIComponent(new URL(url, 'http://x').pathname));
  // The package at /pkg/, the tests' pages and modules at /tests/, the demo everywhere else.
  const [base, rest] = path.startsWith('/pkg/') ? ['pkg', path.slice(5)]
    : path.startsWith('/tests/') ? ['tests', path.slice(7)] : ['web', path.slice(1)];
  const file = resolve(root, base, rest || 'index.html');
  return file.startsWith(resolve(root, base)) ? file : null;
}

async function handle(req, res) {
  try {
    let file = resolvePath(req.url);
    if (!file) throw Object.assign(new Error('outside'), { code: 'ENOENT' });
    if ((await stat(file)).isDirectory()) file = join(file, 'index.html');
    const body = await readFile(file);
    res.writeHead(200, { 'content-type': types[extname(file)] ?? 'application/octet-stream', 'cache-control': 'no-cache' });
    res.end(body);
  } catch (e) {
    res.writeHead(e.code === 'ENOENT' ? 404 : 500, { 'content-type': 'text/plain' });
    res.end(e.code === 'ENOENT' ? 'not found' : String(e));
  }
}

const cert = option('--cert', null);
const server = cert
  ? https({ cert: await readFile(cert), key: await readFile(option('--key', null)) }, handle)
  : http(handle);
server.listen(port, host, () => {
  console.log(`xr-mbt demo: ${cert ? 'https' : 'http'}://${host}:${port}/`);
});
