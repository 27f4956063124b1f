#!/usr/bin/env bash
# Installs spangle into a temporary prefix, builds the out-of-tree example
# plugin against the installed SDK with find_package(spangle), lists it with
# `spangle plugins` and renders the example scene with it. The prefix is
# not /usr/local: the installed program finds plugins under its own prefix,
# the installed package config says that prefix, a plugin configured with no
# build type is still optimised, and spangle-farm is installed beside the
# program.
set -euo pipefail
build="$1"; src="$2"
work="$(mktemp -d)"; trap 'rm -rf "$work"' EXIT
cmake --install "$build" --prefix "$work/prefix" > /dev/null
cmake -S "$src/plugins/examples/toon" -B "$work/toon" -DCMAKE_BUILD_TYPE=Release \
  -Dspangle_DIR="$work/prefix/lib/cmake/spangle" > /dev/null
cmake --build "$work/toon" > /dev/null
spangle="$work/prefix/bin/spangle"
"$spangle" plugins --plugin-path "$work/toon" | grep -E "^surface +toon " > /dev/null
"$spangle" plugins --plugin-path "$work/toon" | grep -E "^light +headlight " > /dev/null
# Without the plugin the scene names a missing shader: exit 2, the searched paths and the RIB line.
set +e
"$spangle" render "$src/plugins/examples/toon/toon.rib" -o "$work/none.exr" -q 2> "$work/err.txt"
code=$?
set -e
[[ $code -eq 2 ]] || { echo "expected exit 2 without the plugin, got $code"; exit 1; }
grep -q "toon.rib:7:" "$work/err.txt" || { echo "no RIB location in: $(cat "$work/err.txt")"; exit 1; }
grep -q "searched" "$work/err.txt" || { echo "no searched paths in: $(cat "$work/err.txt")"; exit 1; }
[[ ! -e "$work/none.exr" ]]
# With it: an image whose centre is lit by the head light in a flat band.
"$spangle" render "$src/plugins/examples/toon/toon.rib" -o "$work/toon.exr" --plugin-path "$work/toon" -q
centre="$(oiiotool "$work/toon.exr" --cut 1x1+80+60 --printstats 2>&1 | grep "Stats Avg" | head -1)"
echo "centre: $centre"
# Cs (0.2, 0.6, 1) times the top band (1.0): the centre faces the light.
echo "$centre" | grep -Eq "Avg: 0\.(19|20)[0-9]* 0\.(59|60)[0-9]* (0\.99|1\.00)" || { echo "unexpected centre colour"; exit 1; }
# The install: spangle-farm beside the program; the config's plugin folder
# is under this prefix.
[[ -x "$work/prefix/bin/spangle-farm" ]] || { echo "spangle-farm is not installed beside the program"; exit 1; }
[[ -f "$work/prefix/lib/spangle/spangle_view.so" ]] || { echo "--view's module is not installed"; exit 1; }
grep -q 'SPANGLE_PLUGIN_INSTALL_DIR "${PACKAGE_PREFIX_DIR}/lib' "$work/prefix/lib/cmake/spangle/spangleConfig.cmake" ||
  { echo "spangleConfig.cmake does not put plugins under its prefix:"; grep PLUGIN_INSTALL "$work/prefix/lib/cmake/spangle/spangleConfig.cmake"; exit 1; }
# Built exactly as the README shows (no build type): optimised.
cmake -S "$src/plugins/examples/toon" -B "$work/toon-plain" -Dspangle_DIR="$work/prefix/lib/cmake/spangle" \
  -DCMAKE_EXPORT_COMPILE_COMMANDS=ON > /dev/null
grep -q -- "-O2" "$work/toon-plain/compile_commands.json" ||
  { echo "a plugin configured without a build type is compiled without -O:"; cat "$work/toon-plain/compile_commands.json"; exit 1; }
# A plugin put in the prefix's plugin folder is found with no --plugin-path.
cmake --build "$work/toon-plain" > /dev/null
cp "$work/toon-plain/toon.so" "$work/prefix/lib/spangle/plugins/"
"$spangle" plugins | grep -E "^surface +toon .*$work/prefix/lib/spangle/plugins/toon.so" > /dev/null ||
  { echo "the installed program does not search its own prefix:"; "$spangle" plugins | head -3; exit 1; }
"$spangle" render "$src/plugins/examples/toon/toon.rib" -o "$work/toon2.exr" -q
echo "example plugin: built, listed, loaded, rendered"
