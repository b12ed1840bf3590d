#!/usr/bin/env bash
# Checks that every relative Markdown link in README.md and docs/*.md points to an existing
# file and, with #anchor, to an existing heading (GitHub's anchor rule). Not part of
# scripts/test.sh. Usage: scripts/check_links.sh   (from anywhere; exit 1 on a broken link)
cd "$(dirname "$0")/.." || exit 2
exec python3 - README.md docs/*.md <<'PY'
import os, re, sys
def slug(h): return re.sub(r'[^\w\- ]', '', h.strip().lower()).replace(' ', '-')
def no_fences(t): return re.sub(r'```.*?```', '', t, flags=re.S)
def strip_code(t): return re.sub(r'`[^`\n]*`', '', no_fences(t))
def anchors(path):
    return {slug(m) for m in re.findall(r'^#+\s+(.*)$', no_fences(open(path).read()), re.M)}
bad = n = 0
for f in sys.argv[1:]:
    for t in re.findall(r'\[[^\]]*\]\(([^)\s]+)\)', strip_code(open(f).read())):
        if re.match(r'^[a-z]+:', t): continue          # http:, https:, mailto:
        n += 1
        p, _, a = t.partition('#')
        target = os.path.normpath(os.path.join(os.path.dirname(f), p)) if p else f
        if not os.path.exists(target): print(f'{f}: no file {t}'); bad += 1
        elif a and target.endswith('.md') and a not in anchors(target): print(f'{f}: no heading {t}'); bad += 1
print(f'{n} relative links, {bad} broken')
sys.exit(1 if bad else 0)
PY
