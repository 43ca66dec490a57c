#!/usr/bin/env bash
# The Python package as a user gets it: the abi3 wheel built by maturin, installed with pip in
# a fresh virtual environment (whose PATH has no Rust toolchain), its pytest suite and the
# README's example run against the installed wheel, and its type stubs checked against it. Used by .ci/run; runnable by hand.
#   FGRCL: the fgrcl binary the comparison tests call (default target/release/fgrcl)
#   POSE_GRAPH: the example's input (default ../shared/datasets/posegraph/sphere2500.g2o,
#               else the committed pose3example fixture)
set -euo pipefail
[ -n "${PY_CI_TRACE:-}" ] && set -x
repo="$(cd "$(dirname "$0")/.." && pwd)"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
fgrcl="${FGRCL:-$repo/target/release/fgrcl}"

start=$(date +%s)
python3 -m venv "$work/build"
"$work/build/bin/pip" install -q "maturin>=1.9,<2"
CARGO_TARGET_DIR="$repo/target" "$work/build/bin/maturin" build --release \
    -m "$repo/python/Cargo.toml" --out "$work/wheels"
wheel=$(ls "$work"/wheels/fgrcl-*-cp39-abi3-*.whl)
echo "python: built $(basename "$wheel") ($(du -h "$wheel" | cut -f1)) in $(( $(date +%s) - start )) s"

python3 -m venv "$work/user"
"$work/user/bin/pip" install -q "$wheel" pytest matplotlib mypy
clean_path="$work/user/bin:/usr/bin:/bin"
if env PATH="$clean_path" sh -c 'command -v cargo rustc' > /dev/null; then
    echo "python: a Rust toolchain is on the clean PATH; the no-Rust check would mean nothing"
    exit 1
fi
set +e
(cd "$work" && env PATH="$clean_path" FGRCL="$fgrcl" python -m pytest -q -p no:cacheprovider "$repo/python/tests")
code=$?
set -e
if [ "$code" -eq 5 ]; then
    echo "python: pytest collected no tests"
    exit 1
elif [ "$code" -ne 0 ]; then
    exit "$code"
fi

# The type stubs agree with the installed module (every name, signature and class).
(cd "$work" && env PATH="$clean_path" python -m mypy.stubtest --ignore-disjoint-bases fgrcl)
# ... and carry the module's docstrings (the Rust doc comments) for editors.
(cd "$work" && env PATH="$clean_path" python "$repo/python/tools/stub_docs.py" --check)

graph="${POSE_GRAPH:-$repo/../shared/datasets/posegraph/sphere2500.g2o}"
[ -f "$graph" ] || graph="$repo/fg-solvers/tests/fixtures/pose3example_prior.g2o"
(cd "$work" && env PATH="$clean_path" python "$repo/python/examples/sphere2500.py" "$graph" \
    --out "$work/example.png" > "$work/example.log" 2>&1) || { cat "$work/example.log"; exit 1; }
grep -q "| jpda | 2 |" "$work/example.log"
python3 -c 'import sys; assert open(sys.argv[1], "rb").read(8) == b"\x89PNG\r\n\x1a\n"' "$work/example.png"
echo "python: example ok ($(basename "$graph"): $(grep '^cost' "$work/example.log"))"
echo "python: wheel, tests and example in $(( $(date +%s) - start )) s"
