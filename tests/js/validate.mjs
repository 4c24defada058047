// Validate glTF/GLB files with the Khronos glTF validator (npm gltf-validator).
// Usage: node validate.mjs FILE [FILE ...]
// Prints one JSON line per file: {file, errors, warnings, infos, hints, messages: [...]}, where
// messages lists every error and warning (code, severity, message, pointer). Exit status 0 when
// every file has no errors, 1 otherwise, 2 on a usage or I/O failure.
import { readFile } from 'node:fs/promises';
import path from 'node:path';
import { createRequire } from 'node:module';

const require = createRequire(import.meta.url);
const validator = require('gltf-validator');

const files = process.argv.slice(2);
if (files.length === 0) {
  console.error('usage: node validate.mjs FILE [FILE ...]');
  process.exit(2);
}
let failed = false;
for (const file of files) {
  const bytes = new Uint8Array(await readFile(file));
  const report = await validator.validateBytes(bytes, {
    uri: path.basename(file),
    maxIssues: 1000,
    externalResourceFunction: (uri) =>
      readFile(path.resolve(path.dirname(file), decodeURIComponent(uri))).then((d) => new Uint8Array(d)),
  });
  const issues = report.issues;
  const messages = issues.messages
    .filter((m) => m.severity <= 1)
    .map(({ code, severity, message, pointer }) => ({ code, severity, message, pointer }));
  console.log(JSON.stringify({
    file,
    validatorVersion: report.validatorVersion,
    errors: issues.numErrors,
    warnings: issues.numWarnings,
    infos: issues.numInfos,
    hints: issues.numHints,
    messages,
    infoCodes: [...new Set(issues.messages.filter((m) => m.severity >= 2).map((m) => m.code))],
  }));
  if (issues.numErrors > 0) failed = true;
}
process.exit(failed ? 1 : 0);
