#!/usr/bin/env bash
# The Python package's tests (python/tests, pytest).
#
# Default (what .ci/run does): the extension is built by cargo inside the workspace's own
# build (`cargo build --workspace --lib --examples --tests` unifies the features the test build
# has, so every dependency's artifact is reused and only the bindings compile), the package is
# assembled around it in a temporary directory, and pytest runs against that.
#
# PIP=1: the user's path instead, `pip install ./python` (maturin builds the extension in the
# release profile: a build of every dependency of its own, about 15 minutes on 2 cores), then
# pytest against the installed package.
set -euo pipefail
cd "$(dirname "$0")/.."

# Ray for the distributed trainers' tests (a local cluster on 127.0.0.1; usage statistics off),
# safetensors for writing networks trained elsewhere as a model directory; the independent
# readers of our MCAP recordings and live view (mcap + mcap-protobuf-support, protobuf,
# websockets for a client of the Foxglove protocol); Cyclone DDS, the independent ROS 2 peer of
# the bridge's tests.
python3 -m pip install --quiet --disable-pip-version-check "numpy>=1.24" "gymnasium>=1.0" "pytest>=7" \
  "safetensors>=0.4" \
  "ray>=2.40" \
  "mcap>=1.2" "mcap-protobuf-support>=0.5" "protobuf>=5.29.6" "websockets>=13" \
  "cyclonedds==11.0.1"
export RAY_USAGE_STATS_ENABLED=0

if [ "${PIP:-0}" = "1" ]; then
  python3 -m pip install --quiet --disable-pip-version-check ./python
  python3 -m pytest -q python/tests --ignore=python/tests/test_distributed.py \
    --ignore=python/tests/test_ros2.py
  unshare --net --map-root-user \
    python3 scripts/loopback_netns.py python3 -m pytest -q python/tests/test_distributed.py
  exec unshare --net --map-root-user \
    python3 scripts/loopback_netns.py --veth python3 -m pytest -q python/tests/test_ros2.py
fi

# An extension module: no link to a libpython (the interpreter that imports it provides one).
export PYO3_BUILD_EXTENSION_MODULE=1
export PYO3_PYTHON="${PYO3_PYTHON:-$(command -v python3)}"
cargo build --workspace --lib --examples --tests --quiet
site=$(mktemp -d)
trap 'rm -rf "$site"' EXIT
cp -r python/locotouch "$site/"
suffix=$(python3 -c 'import sysconfig; print(sysconfig.get_config_var("EXT_SUFFIX"))')
cp target/debug/lib_locotouch.so "$site/locotouch/_locotouch$suffix"
# The Ray tests in a network namespace whose only interface is the loopback (a local
# two-node cluster; no packet can leave 127.0.0.1), the rest as they are.
PYTHONPATH="$site" python3 -m pytest -q python/tests --ignore=python/tests/test_distributed.py \
  --ignore=python/tests/test_ros2.py "$@"
PYTHONPATH="$site" unshare --net --map-root-user \
  python3 scripts/loopback_netns.py python3 -m pytest -q python/tests/test_distributed.py "$@"
# The ROS 2 bridge against Cyclone DDS, in a namespace with a veth pair besides the loopback
# (its counters show that nothing left 127.0.0.1).
PYTHONPATH="$site" unshare --net --map-root-user \
  python3 scripts/loopback_netns.py --veth python3 -m pytest -q python/tests/test_ros2.py "$@"
