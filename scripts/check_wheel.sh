#!/usr/bin/env bash
# Build the wheel, install it into a fresh venv and use it from outside the checkout: the public
# API contract, the import-weight test and a quick end-to-end reproduction against the installed
# package (not the source tree). torch is pinned to the CPU build 2.13.0 first, as in setup.sh.
# Usage: bash scripts/check_wheel.sh   (WHEEL_VENV=path to reuse a venv between runs)
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
PY=${PYTHON:-python3}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
venv=${WHEEL_VENV:-$work/venv}

"$repo/.venv/bin/python" -m pip wheel -q --no-deps -w "$work/dist" "$repo"
wheel=$(ls "$work"/dist/torchrc-*.whl)
echo "built $(basename "$wheel")"
# the data files every install needs (a data folder without __init__.py was once left out)
for f in LICENSE torchrc/py.typed torchrc/configs/reservoir.yaml torchrc/configs/search/reservoir.yaml \
         torchrc/robots/asimo/asimo.urdf torchrc/robots/talos/robot.yaml; do
  "$repo/.venv/bin/python" -c "import sys, zipfile; names = zipfile.ZipFile(sys.argv[1]).namelist(); \
sys.exit(0 if any(n == sys.argv[2] or n.endswith('/licenses/' + sys.argv[2]) for n in names) \
else f'the wheel lacks {sys.argv[2]}')" "$wheel" "$f"
done

[ -x "$venv/bin/python" ] || "$PY" -m venv "$venv"
"$venv/bin/python" -m pip install -q --upgrade pip
"$venv/bin/python" -c "import torch" 2>/dev/null || "$venv/bin/python" -m pip install -q "torch==2.13.0"
"$venv/bin/python" -m pip install -q --force-reinstall --no-deps "$wheel"
"$venv/bin/python" -m pip install -q "$wheel" pytest hypothesis

# Run from a folder outside the checkout, on copies of the tests, so `import torchrc` can only
# find the installed wheel.
mkdir -p "$work/run/tests"
cp "$repo"/tests/conftest.py "$repo"/tests/test_api_contract.py "$repo"/tests/test_imports.py \
   "$work/run/tests/"
cd "$work/run"
"$venv/bin/python" - <<'PY'
import pathlib, torchrc
where = pathlib.Path(torchrc.__file__).resolve()
assert "site-packages" in where.parts, f"torchrc imported from {where}, not from the wheel"
print(f"torchrc {torchrc.__version__} from {where.parent}")
PY
"$venv/bin/python" -m pytest -q -p no:cacheprovider tests
"$venv/bin/torchrc" reproduce --quick --no-progress --seeds 1 --models reservoir,mlp --out "$work/quick"
test -s "$work/quick/report.md"
echo "wheel check passed"
