#!/usr/bin/env bash
# Does exactly what a newcomer does: a fresh clone in a temporary folder, a new
# virtualenv, clean caches, then the README's two commands. Prints the time from
# clone to the first picture of the main job.
set -euo pipefail
src=$(cd "$(dirname "$0")/.." && pwd)
work=$(mktemp -d /tmp/cloudforest-fresh.XXXXXX)
export XDG_CACHE_HOME="$work/cache"
t0=$(date +%s)
git clone -q "$src" "$work/repo"
cd "$work/repo"
FRAMES=${FRAMES:-10} bash scripts/run.sh --headless
first=$(stat -c %Y out/flythrough/frame_0000.png)
echo "clone to first picture: $(( first - t0 )) s"
bash scripts/test.sh -q
echo "fresh clone in $work: both commands passed"
