#!/usr/bin/env bash
# Builds the book (docs/, with docs/SUMMARY.md its contents) with mdBook
# into out/book/, and fails on anything mdBook warns of (a chapter that is
# missing, HTML it cannot close). MDBOOK is the binary (default: mdbook on
# the PATH); .ci/run installs it.
#   tools/book.sh
set -euo pipefail
cd "$(dirname "$0")/.."
mdbook=${MDBOOK:-mdbook}
command -v "$mdbook" >/dev/null 2>&1 || { echo "book.sh: no mdbook ($mdbook): cargo install mdbook --locked" >&2; exit 2; }
log=$(mktemp)
"$mdbook" build 2>&1 | tee "$log"
if grep -q -E "WARN|ERROR" "$log"; then
    echo "book.sh: mdBook warned; fix the chapters above" >&2
    exit 1
fi
echo "the book: out/book/index.html ($(ls out/book/*.html | wc -l) pages)"
