#!/usr/bin/env node
// Validates a .glb (or .gltf) with the Khronos glTF validator and prints the issue counts as
// JSON on stdout. Exit status: 0 no errors, 1 validation errors, 2 usage, I/O or setup problems.
// Usage: node tools/validate_gltf.mjs FILE.glb
import { readFile } from 'node:fs/promises';
import { createRequire } from 'node:module';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const here = path.dirname(fileURLToPath(import.meta.url));

function fail(message) {
  process.stderr.write(`validate_gltf: ${message}\n`);
  process.exit(2);
}

function describe(issue) {
  return `${issue.code}: ${issue.message}${issue.pointer ? ` at ${issue.pointer}` : ''}`;
}

const args = process.argv.slice(2);
if (args.length !== 1 || args[0].startsWith('-')) fail('usage: node tools/validate_gltf.mjs FILE.glb');

// tools/setup installs the validator beside this script, whatever the caller's working folder.
let validator;
try {
  validator = createRequire(import.meta.url)(path.join(here, 'node_modules', 'gltf-validator'));
} catch (e) {
  fail(`cannot load gltf-validator from ${path.join(here, 'node_modules')} (run tools/setup): ${e.message}`);
}

const file = path.resolve(args[0]);
let bytes;
try {
  bytes = await readFile(file);
} catch (e) {
  fail(`cannot read ${file}: ${e.message}`);
}

let report;
try {
  report = await validator.validateBytes(new Uint8Array(bytes), {
    uri: path.basename(file),
    maxIssues: 0,  // unlimited
    writeTimestamp: false,
    externalResourceFunction: (uri) =>
      readFile(path.resolve(path.dirname(file), decodeURIComponent(uri))).then((b) => new Uint8Array(b)),
  });
} catch (e) {
  fail(`cannot validate ${file}: ${e}`);
}

const { issues } = report;
const bySeverity = (severity) => issues.messages.filter((m) => m.severity === severity).map(describe);
console.log(JSON.stringify({
  file,
  numErrors: issues.numErrors,
  numWarnings: issues.numWarnings,
  numInfos: issues.numInfos,
  numHints: issues.numHints,
  errors: bySeverity(0),
  warnings: bySeverity(1),
}));
process.exitCode = issues.numErrors === 0 ? 0 : 1;
